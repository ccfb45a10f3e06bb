<?xml version="1.0" encoding="UTF-8"?>
<!-- A user's own parameters file for carparam's "own car" test: the reference car (data/cars/f3-ref,
     same figures) written in another layout, with other element names and units (g, mm, cm2, deg,
     kN/m, N.s/mm, %, ms). Origin on the ground below the front axle centre; x rearward, z up. -->
<Car model="OC-1">
  <Body>
    <Weight unit="g">497000</Weight>
    <CentreOfGravity unit="mm" X="1720" Y="0" Z="300"/>
    <MomentsOfInertia unit="kg.m2" Roll="45.0" Pitch="380.0" Yaw="400.0"/>
    <RideHeightRef position="front" unit="mm" X="350" Z="35"/>
    <RideHeightRef position="rear" unit="mm" X="2600" Z="60"/>
  </Body>
  <Pilot>
    <Weight unit="g">80000</Weight>
    <CentreOfGravity unit="mm" X="1300" Z="250"/>
  </Pilot>
  <Ballast>
    <Weight unit="g">10000</Weight>
    <CentreOfGravity unit="mm" X="1000" Y="0" Z="50"/>
  </Ballast>
  <Suspension>
    <Corner side="F">
      <WheelCentre unit="mm" X="0" HalfTrack="800"/>
      <UnsprungWeight unit="g">20000</UnsprungWeight>
      <WheelInertia unit="kg.m2">0.75</WheelInertia>
      <Spring Stiffness="130" Stiffness_unit="kN/m" MotionRatio="1.0"/>
      <ThirdSpring Stiffness="200" Stiffness_unit="kN/m" MotionRatio="1.0"/>
      <Stabiliser Stiffness="40" Stiffness_unit="N.m/deg" Ratio="1600" Ratio_unit="mm"/>
      <Damper unit="N·s/mm" Coefficient="5.0"/>
      <ThirdDamper unit="N·s/mm" Coefficient="3.0"/>
      <Camber unit="deg">-3.0</Camber>
      <Tyre File="tyres/front.tir"/>
      <Caliper unit="cm2" PistonArea="40.72"/>
      <Disc unit="mm" EffectiveRadius="115"/>
      <Pad Mu="0.45"/>
    </Corner>
    <Corner side="R">
      <WheelCentre unit="mm" X="2880" HalfTrack="775"/>
      <UnsprungWeight unit="g">23000</UnsprungWeight>
      <WheelInertia unit="kg.m2">0.95</WheelInertia>
      <Spring Stiffness="110" Stiffness_unit="kN/m" MotionRatio="1.0"/>
      <ThirdSpring Stiffness="150" Stiffness_unit="kN/m" MotionRatio="1.0"/>
      <Stabiliser Stiffness="25" Stiffness_unit="N.m/deg" Ratio="1500" Ratio_unit="mm"/>
      <Damper unit="N·s/mm" Coefficient="4.5"/>
      <ThirdDamper unit="N·s/mm" Coefficient="2.5"/>
      <Camber unit="deg">-1.5</Camber>
      <Tyre File="tyres/rear.tir"/>
      <Caliper unit="cm2" PistonArea="24.63"/>
      <Disc unit="mm" EffectiveRadius="110"/>
      <Pad Mu="0.45"/>
    </Corner>
  </Suspension>
  <PowerUnit>
    <Map>
      <Rpm unit="rpm">1000 1500 2000 2500 3000 3500 4000 4500 5000 5500 6000 6500 7000 7500 8000 8500</Rpm>
      <Pedal unit="%">0 25 50 75 100</Pedal>
      <Torque unit="N.m">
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
    </Torque>
    </Map>
    <RotatingInertia unit="kg.m2">0.05</RotatingInertia>
  </PowerUnit>
  <Transmission>
    <Gears>2.92 2.17 1.76 1.49 1.30 1.16</Gears>
    <FinalDrive>3.10</FinalDrive>
    <Primary>1.0</Primary>
    <Efficiency unit="%">92</Efficiency>
    <ShiftTime unit="ms">60</ShiftTime>
  </Transmission>
</Car>
