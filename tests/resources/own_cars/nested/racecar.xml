<?xml version="1.0" encoding="UTF-8"?>
<!-- An own-car layout in metric units with other words: mass properties apart, pilot, stabiliser. -->
<Vehicle>
  <MassProperties>
    <Sprung>
      <Mass unit="kg">497.0</Mass>
      <CentreOfGravity unit="m" X="1.72" Y="0.0" Z="0.3"/>
      <RollInertia unit="kg.m2">45.0</RollInertia>
      <PitchInertia unit="kg.m2">380.0</PitchInertia>
      <YawInertia unit="kg.m2">400.0</YawInertia>
    </Sprung>
    <Pilot>
      <Mass unit="g">80000.0</Mass>
      <CentreOfGravity unit="cm" X="130.0" Y="0.0" Z="25.0"/>
    </Pilot>
    <Ballast>
      <Mass unit="kg">10.0</Mass>
      <Position unit="mm" X="1000.0" Y="0.0" Z="50.0"/>
    </Ballast>
  </MassProperties>
  <RideHeight>
    <Front unit="mm" X="350.0" Z="35.0"/>
    <Rear unit="mm" X="2600.0" Z="60.0"/>
  </RideHeight>
  <Suspension>
    <Front>
      <Wheel>
        <Centre unit="m" x="0.0" y="0.8" z="0.28"/>
        <UnsprungMass unit="kg">20.0</UnsprungMass>
        <SpinInertia unit="kg.mm2">750000.0</SpinInertia>
        <TyreFile>tyres/front.tir</TyreFile>
        <LoadedRadius unit="m">0.283</LoadedRadius>
      </Wheel>
      <CornerSpring Rate_unit="kN/m" Rate="130.0" MotionRatio="1.0"/>
      <Heave SpringRate_unit="kN/m" SpringRate="200.0" MotionRatio="1.0" DamperRate_unit="N.s/m" DamperRate="3000.0"/>
      <Stabiliser Rate_unit="N.m/rad" Rate="2291.831180523293" MotionRatio_unit="mm" MotionRatio="1600.0"/>
      <CornerDamper unit="N.s/m" Rate="5000.0"/>
      <StaticCamber unit="rad">-0.05235987755982989</StaticCamber>
      <Brakes PistonArea_unit="cm2" PistonArea="40.72" EffectiveRadius_unit="m" EffectiveRadius="0.115" PadFriction="0.45"/>
    </Front>
    <Rear>
      <Wheel>
        <Centre unit="m" x="2.88" y="0.775" z="0.28"/>
        <UnsprungMass unit="kg">23.0</UnsprungMass>
        <SpinInertia unit="kg.mm2">950000.0</SpinInertia>
        <TyreFile>tyres/rear.tir</TyreFile>
        <LoadedRadius unit="m">0.283</LoadedRadius>
      </Wheel>
      <CornerSpring Rate_unit="kN/m" Rate="110.0" MotionRatio="1.0"/>
      <Heave SpringRate_unit="kN/m" SpringRate="150.0" MotionRatio="1.0" DamperRate_unit="N.s/m" DamperRate="2500.0"/>
      <Stabiliser Rate_unit="N.m/rad" Rate="1432.3944878270581" MotionRatio_unit="mm" MotionRatio="1500.0"/>
      <CornerDamper unit="N.s/m" Rate="4500.0"/>
      <StaticCamber unit="rad">-0.026179938779914945</StaticCamber>
      <Brakes PistonArea_unit="cm2" PistonArea="24.63" EffectiveRadius_unit="m" EffectiveRadius="0.11" PadFriction="0.45"/>
    </Rear>
  </Suspension>
  <Powertrain type="engine">
    <Engine>
      <SpeedBreakpoints unit="rad/s">104.71975511965977 157.07963267948966 209.43951023931953 261.79938779914943 314.1592653589793 366.51914291880917 418.87902047863906 471.23889803846896 523.5987755982989 575.9586531581288 628.3185307179587 680.6784082777884 733.0382858376183 785.3981633974482 837.7580409572781 890.117918517108</SpeedBreakpoints>
      <ThrottleBreakpoints>0.0 0.25 0.5 0.75 1.0</ThrottleBreakpoints>
      <TorqueMap unit="N.m">
        -23.5 44.9 113.2 181.6 250.0
        -25.3 53.5 132.4 211.2 290.0
        -27.1 59.7 146.5 233.2 320.0
        -28.8 64.6 158.1 251.5 345.0
        -30.6 68.3 167.2 266.1 365.0
        -32.4 72.0 176.3 280.7 385.0
        -34.1 74.4 182.9 291.5 400.0
        -35.9 76.1 188.1 300.0 412.0
        -37.6 77.3 192.2 307.1 422.0
        -39.4 77.4 194.3 311.1 428.0
        -41.2 76.6 194.4 312.2 430.0
        -42.9 72.8 188.5 304.3 420.0
        -44.7 66.5 177.6 288.8 400.0
        -46.5 57.6 161.8 265.9 370.0
        -48.2 47.3 142.9 238.4 334.0
        -50.0 35.0 120.0 205.0 290.0
      </TorqueMap>
      <RotatingInertia unit="kg.m2">0.05</RotatingInertia>
    </Engine>
    <Gearbox>
      <Ratios>2.92 2.17 1.76 1.49 1.3 1.16</Ratios>
      <FinalDrive>3.1</FinalDrive>
      <Efficiency>0.92</Efficiency>
      <UpshiftTime unit="s">0.06</UpshiftTime>
    </Gearbox>
    <Hybrid MaxTorque_unit="N.m" MaxTorque="0.0" MaxPower_unit="kW" MaxPower="0.0"/>
  </Powertrain>
</Vehicle>
