<?xml version="1.0" encoding="UTF-8"?>
<!-- An own-car layout with Dymola-style names: one flat list of modifiers. -->
<modelParameters>
  <Real name="chassis.m" unit="kg" value="497.0"/>
  <Real name="chassis.r_CM[1]" unit="mm" value="1720.0"/>
  <Real name="chassis.r_CM[2]" unit="mm" value="0.0"/>
  <Real name="chassis.r_CM[3]" unit="mm" value="300.0"/>
  <Real name="chassis.I[1,1]" unit="kg.m2" value="45.0"/>
  <Real name="chassis.I[2,2]" unit="kg.m2" value="380.0"/>
  <Real name="chassis.I[3,3]" unit="kg.m2" value="400.0"/>
  <Real name="driver.m" unit="kg" value="80.0"/>
  <Real name="driver.r_CM[1]" unit="mm" value="1300.0"/>
  <Real name="driver.r_CM[2]" unit="mm" value="0.0"/>
  <Real name="driver.r_CM[3]" unit="mm" value="250.0"/>
  <Real name="ballast.m" unit="kg" value="10.0"/>
  <Real name="ballast.r_CM[1]" unit="mm" value="1000.0"/>
  <Real name="ballast.r_CM[2]" unit="mm" value="0.0"/>
  <Real name="ballast.r_CM[3]" unit="mm" value="50.0"/>
  <Real name="rideHeightF.r_0[1]" unit="mm" value="350.0"/>
  <Real name="rideHeightF.r_0[3]" unit="mm" value="35.0"/>
  <Real name="rideHeightR.r_0[1]" unit="mm" value="2600.0"/>
  <Real name="rideHeightR.r_0[3]" unit="mm" value="60.0"/>
  <Real name="wheelFL.r_0[1]" unit="mm" value="0.0"/>
  <Real name="wheelFL.r_0[2]" unit="mm" value="800.0"/>
  <Real name="wheelFL.r_0[3]" unit="mm" value="280.0"/>
  <Real name="suspF.m_unsprung" unit="kg" value="20.0"/>
  <Real name="wheelF.J" unit="kg.m2" value="0.75"/>
  <Real name="suspF.spring.c" unit="N/mm" value="130.0"/>
  <Real name="suspF.spring.MR" unit="1" value="1.0"/>
  <Real name="suspF.heave.c" unit="N/mm" value="200.0"/>
  <Real name="suspF.heave.MR" unit="1" value="1.0"/>
  <Real name="suspF.arb.c" unit="N.m/deg" value="40.0"/>
  <Real name="suspF.arb.MR" unit="m" value="1.6"/>
  <Real name="suspF.damper.d" unit="N.s/mm" value="5.0"/>
  <Real name="suspF.heaveDamper.d" unit="N.s/mm" value="3.0"/>
  <Real name="suspF.camber0" unit="deg" value="-3.0"/>
  <String name="tyreF.fileName" value="tyres/front.tir"/>
  <Real name="tyreF.R0" unit="mm" value="290.0"/>
  <Real name="brakeF.A_piston" unit="mm2" value="4072.0000000000005"/>
  <Real name="brakeF.r_eff" unit="mm" value="115.0"/>
  <Real name="brakeF.mu" unit="1" value="0.45"/>
  <Real name="suspF.hp.lcaFront.r[1]" unit="mm" value="-150.0"/>
  <Real name="suspF.hp.lcaFront.r[2]" unit="mm" value="320.0"/>
  <Real name="suspF.hp.lcaFront.r[3]" unit="mm" value="120.0"/>
  <Real name="wheelRL.r_0[1]" unit="mm" value="2880.0"/>
  <Real name="wheelRL.r_0[2]" unit="mm" value="775.0"/>
  <Real name="wheelRL.r_0[3]" unit="mm" value="280.0"/>
  <Real name="suspR.m_unsprung" unit="kg" value="23.0"/>
  <Real name="wheelR.J" unit="kg.m2" value="0.95"/>
  <Real name="suspR.spring.c" unit="N/mm" value="110.0"/>
  <Real name="suspR.spring.MR" unit="1" value="1.0"/>
  <Real name="suspR.heave.c" unit="N/mm" value="150.0"/>
  <Real name="suspR.heave.MR" unit="1" value="1.0"/>
  <Real name="suspR.arb.c" unit="N.m/deg" value="25.0"/>
  <Real name="suspR.arb.MR" unit="m" value="1.5"/>
  <Real name="suspR.damper.d" unit="N.s/mm" value="4.5"/>
  <Real name="suspR.heaveDamper.d" unit="N.s/mm" value="2.5"/>
  <Real name="suspR.camber0" unit="deg" value="-1.5"/>
  <String name="tyreR.fileName" value="tyres/rear.tir"/>
  <Real name="tyreR.R0" unit="mm" value="290.0"/>
  <Real name="brakeR.A_piston" unit="mm2" value="2463.0"/>
  <Real name="brakeR.r_eff" unit="mm" value="110.0"/>
  <Real name="brakeR.mu" unit="1" value="0.45"/>
  <Real name="suspR.hp.lcaFront.r[1]" unit="mm" value="-150.0"/>
  <Real name="suspR.hp.lcaFront.r[2]" unit="mm" value="320.0"/>
  <Real name="suspR.hp.lcaFront.r[3]" unit="mm" value="120.0"/>
  <RealArray name="engine.w_table" unit="rpm">1000.0 1500.0000000000002 2000.0 2500.0 3000.0000000000005 3500.0 4000.0 4500.0 5000.0 5500.0 6000.000000000001 6500.0 7000.0 7500.0 8000.0 8500.0</RealArray>
  <RealArray name="engine.throttle_table" unit="1">0.0 0.25 0.5 0.75 1.0</RealArray>
  <RealArray name="engine.tau_table" unit="N.m">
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
  </RealArray>
  <Real name="engine.J" unit="kg.m2" value="0.05"/>
  <RealArray name="gearbox.ratios" unit="1">2.92 2.17 1.76 1.49 1.3 1.16</RealArray>
  <Real name="finalDrive.ratio" unit="1" value="3.1"/>
  <Real name="primaryDrive.ratio" unit="1" value="1.0"/>
  <Real name="driveline.eta" unit="1" value="0.92"/>
  <Real name="gearbox.t_shift" unit="s" value="0.06"/>
  <Real name="motor.tau_max" unit="N.m" value="0.0"/>
  <Real name="motor.P_max" unit="kW" value="0.0"/>
  <String name="powertrain.method" value="engine"/>
</modelParameters>
