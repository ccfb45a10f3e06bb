<?xml version="1.0" encoding="UTF-8"?>
<!-- An own-car layout in imperial units: nested, occupants grouped, hardpoints beside the parameters. -->
<Racecar>
  <Body>
    <Weight unit="lb">1095.6974430588414</Weight>
    <CG unit="in" x="67.71653543307087" y="0.0" z="11.811023622047244"/>
    <Inertia unit="lb.in2" Ixx="153772.73541942297" Iyy="1298525.3213195717" Izz="1366868.7592837596"/>
    <RideHeightPoint id="Front" unit="in" x="13.77952755905512" z="1.377952755905512"/>
    <RideHeightPoint id="Rear" unit="in" x="102.36220472440945" z="2.3622047244094486"/>
  </Body>
  <Occupants>
    <Occupant name="Driver">
      <Weight unit="lb">176.36980974790202</Weight>
      <Location unit="in" x="51.181102362204726" y="0.0" z="9.84251968503937"/>
    </Occupant>
    <Occupant name="Ballast">
      <Weight unit="lb">22.046226218487753</Weight>
      <Location unit="in" x="39.37007874015748" y="0.0" z="1.9685039370078743"/>
    </Occupant>
  </Occupants>
  <Axle id="Front">
    <WheelCentre unit="in" x="0.0" y="31.49606299212599" z="11.02"/>
    <UnsprungWeight unit="lb">44.092452436975506</UnsprungWeight>
    <WheelInertia unit="lb.ft2">17.79777030317395</WheelInertia>
    <Spring rate_unit="lbf/in" rate="742.3191301152438" motion_ratio="1.0"/>
    <ThirdSpring rate_unit="lbf/in" rate="1142.029430946529" motion_ratio="1.0"/>
    <AntiRollBar rate_unit="lbf.ft/deg" rate="29.502485971090614" lever_ratio_unit="in" lever_ratio="62.99212598425198"/>
    <Damper rate_unit="lbf.s/in" rate="28.55073577366322"/>
    <ThirdDamper rate_unit="lbf.s/in" rate="17.130441464197933"/>
    <Camber unit="deg">-3.0</Camber>
    <Tyre file="tyres/front.tir" unloaded_radius_unit="in" unloaded_radius="11.4"/>
    <Brake piston_area_unit="in2" piston_area="6.311612623225247" effective_radius_unit="in" effective_radius="4.52755905511811" pad_mu="0.45"/>
    <Hardpoints unit="in">
      <Point name="LowerWishboneFront" x="-8" y="10.5" z="5.1"/>
      <Point name="UpperWishboneRear" x="6" y="12.2" z="13.0"/>
      <Point name="PushrodOutboard" x="0.5" y="29.5" z="7.9"/>
    </Hardpoints>
  </Axle>
  <Axle id="Rear">
    <WheelCentre unit="in" x="113.38582677165354" y="30.511811023622048" z="11.02"/>
    <UnsprungWeight unit="lb">50.70632030252183</UnsprungWeight>
    <WheelInertia unit="lb.ft2">22.54384238402034</WheelInertia>
    <Spring rate_unit="lbf/in" rate="628.1161870205908" motion_ratio="1.0"/>
    <ThirdSpring rate_unit="lbf/in" rate="856.5220732098966" motion_ratio="1.0"/>
    <AntiRollBar rate_unit="lbf.ft/deg" rate="18.439053731931637" lever_ratio_unit="in" lever_ratio="59.05511811023622"/>
    <Damper rate_unit="lbf.s/in" rate="25.695662196296897"/>
    <ThirdDamper rate_unit="lbf.s/in" rate="14.27536788683161"/>
    <Camber unit="deg">-1.5</Camber>
    <Tyre file="tyres/rear.tir" unloaded_radius_unit="in" unloaded_radius="11.4"/>
    <Brake piston_area_unit="in2" piston_area="3.8176576353152707" effective_radius_unit="in" effective_radius="4.330708661417323" pad_mu="0.45"/>
    <Hardpoints unit="in">
      <Point name="LowerWishboneFront" x="105.4" y="10.5" z="5.1"/>
      <Point name="UpperWishboneRear" x="119.4" y="12.2" z="13.0"/>
      <Point name="PushrodOutboard" x="113.9" y="28.51" z="7.9"/>
    </Hardpoints>
  </Axle>
  <Engine>
    <Speed unit="rpm">1000.0 1500.0000000000002 2000.0 2500.0 3000.0000000000005 3500.0 4000.0 4500.0 5000.0 5500.0 6000.000000000001 6500.0 7000.0 7500.0 8000.0 8500.0</Speed>
    <Throttle unit="%">0.0 25.0 50.0 75.0 100.0</Throttle>
    <Torque unit="lbf.ft">
      -17.332710508015733 33.116540502549206 83.49203529818644 133.94128630875136 184.3905373193163
      -18.660322376714813 39.45957498633369 97.65322856430993 155.77312592735842 213.89302329040692
      -19.98793424541389 44.03246031185274 108.05285486911936 171.99949321145826 236.01988776872489
      -21.24178989918524 47.64651484331133 116.60857580073564 185.4968805432322 254.45894150065652
      -22.56940176788432 50.375494795637216 123.32039135915875 196.2652879226803 269.2101844862018
      -23.897013636583395 53.1044747479631 130.03220691758187 207.03369530212836 283.96142747174713
      -25.15086929035475 54.87462390622854 134.90011710281183 214.99936651432282 295.0248597109061
      -26.47848115905382 56.12847955999988 138.7354402790536 221.26864478317958 303.87560550223327
      -27.732336812825174 57.0135541391326 141.75944509109038 226.50533604304817 311.25122699500594
      -29.05994868152425 57.087310354060335 143.30832560457264 229.45558464015724 315.67659989066954
      -30.38756055022333 56.497260634638515 143.38208181950037 230.2669030043622 317.15172418922407
      -31.64141620399468 53.69452446738491 139.0304651387645 224.44016202507183 309.7761026964514
      -32.96902807269376 49.047882926938144 130.99103771164232 213.00794871127422 295.0248597109061
      -34.29663994139283 42.48357979837048 119.33755575306152 196.11777549282482 272.89799523258813
      -35.550495595164186 34.886689660814646 105.39763113172121 175.83481638770004 246.3457578586066
      -36.878107463863266 25.814675224704285 88.50745791327184 151.20024060183937 213.89302329040692
    </Torque>
    <Inertia unit="lb.ft2">1.186518020211597</Inertia>
  </Engine>
  <Transmission>
    <GearRatios>2.92 2.17 1.76 1.49 1.3 1.16</GearRatios>
    <FinalDrive>3.1</FinalDrive>
    <PrimaryRatio>1.0</PrimaryRatio>
    <Efficiency unit="%">92.0</Efficiency>
    <ShiftTime unit="ms">60.0</ShiftTime>
  </Transmission>
  <Powertrain method="engine"/>
</Racecar>
