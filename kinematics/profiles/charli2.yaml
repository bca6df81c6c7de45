# CHARLI-2 robot profile (J. Han, 2012 dissertation, Virginia Tech).
#
# Every number says where it comes from: a table or section of the dissertation, a named
# datasheet, or "assumed: ..." with the assumption. The text gives no numeric link lengths,
# sole size or link COM positions; those are assumptions scaled to the 1.41 m, 12.1 kg robot
# of Table 6.1, and a user with the real drawings should override them.
#
# Units: lengths m, masses kg, inertias kg m^2, angles deg (converted to rad on load),
# torques N m, currents A, voltages V, speeds rpm at the servo output shaft.
# Frames: pelvis frame x forward, y left, z up, origin midway between the hip origins.
# Each leg's hip origin frame 0 (Fig. 2.1) sits at (0, +/-hip_spacing/2, 0) in the pelvis
# frame with the same axes. Joint angles follow Table 2.1 (same convention for both legs).

schema_version: 1
name: CHARLI-2
description: Full-sized humanoid, 1.41 m, 12.1 kg, 6-DOF legs driven by Dynamixel EX-106+ servos.

dh:
  source: "Table 2.1 (D-H parameters of CHARLI-2's leg); foot frame rotation Eq. 2.8"
  # theta_offset and alpha in degrees; a and d are a link length symbol (l3, l4, l6) or metres.
  rows:
    - {theta_offset_deg: 90,  alpha_deg: 90,  a: 0,  d: 0}
    - {theta_offset_deg: -90, alpha_deg: -90, a: 0,  d: 0}
    - {theta_offset_deg: 0,   alpha_deg: 0,   a: l3, d: 0}
    - {theta_offset_deg: 0,   alpha_deg: 0,   a: l4, d: 0}
    - {theta_offset_deg: 0,   alpha_deg: 90,  a: 0,  d: 0}
    - {theta_offset_deg: 0,   alpha_deg: 0,   a: l6, d: 0}
  foot_rotation: [[0, 0, -1], [0, 1, 0], [1, 0, 0]]

links:
  l3: {value: 0.30, source: "assumed: hip to knee; the text gives no link lengths. Chosen so hip height ~0.68 m on the 1.41 m robot (Table 6.1)"}
  l4: {value: 0.30, source: "assumed: knee to ankle, equal to l3 as in Figs. 5.22-5.23's proportions"}
  l6: {value: 0.08, source: "assumed: ankle axis to sole"}

hip_spacing: {value: 0.16, source: "assumed: lateral distance between the two hip origins; shoulders at +/-0.184 m (Fig. 7.9 text)"}

sole:
  length: {value: 0.24, source: "assumed: foot sole length (x)"}
  width:  {value: 0.14, source: "assumed: foot sole width (y)"}
  center_offset: {value: [0.02, 0.0], source: "assumed: sole centre 2 cm ahead of the ankle axis, in the right foot's frame (x, y; the left sole mirrors it)"}
  height: {value: 0.06, source: "assumed: height of the foot box used for foot-foot collision"}

joints:
  # Limits in degrees, Table 2.1 signs: hip pitch + swings the foot backward, knee + flexes,
  # hip roll + moves the foot to +y. The dual-servo joints drive through 1:3 gears, so their
  # range cannot exceed the EX-106+'s 251 deg / 3 = 83.7 deg (the loader checks this).
  hip_yaw:     {min_deg: -45, max_deg: 45, source: "assumed mechanical limit"}
  hip_roll:    {min_deg: -30, max_deg: 30, source: "assumed: within 251/3 deg of servo range"}
  hip_pitch:   {min_deg: -62, max_deg: 20, source: "assumed: within 251/3 deg of servo range"}
  knee:        {min_deg: 0,   max_deg: 82, source: "assumed: within 251/3 deg of servo range"}
  ankle_pitch: {min_deg: -60, max_deg: 60, source: "assumed mechanical limit"}
  ankle_roll:  {min_deg: -30, max_deg: 30, source: "assumed mechanical limit"}

bodies:
  # Leg bodies ride on the link after the named joint (Fig. 3.1's three concentrated masses).
  # com is the link's centre of mass in the hip origin frame 0 with every joint at zero
  # (straight leg), so it does not depend on D-H frame orientations. They are the right leg's;
  # the left leg carries their mirror images (y -> -y).
  # inertia about the COM in those axes: (Ixx, Iyy, Izz) as here (Table 5.2), or with the
  # products (Ixx, Iyy, Izz, Ixy, Ixz, Iyz).
  thigh:
    joint: hip_pitch
    mass: {value: 1.729, source: "Table 5.1"}
    inertia: {value: [0.020246, 0.021065, 0.001386], source: "Table 5.2"}
    com: {value: [0.0, 0.0, -0.12], source: "assumed: 40 % of l3 below the hip (batteries in the thighs, section 6.2.2)"}
  shin:
    joint: knee
    mass: {value: 0.783, source: "Table 5.1"}
    inertia: {value: [0.011036, 0.011152, 0.000296], source: "Table 5.2"}
    com: {value: [0.0, 0.0, -0.42], source: "assumed: 40 % of l4 below the knee"}
  foot:
    joint: ankle_roll
    mass: {value: 0.886, source: "Table 5.1"}
    inertia: {value: [0.001189, 0.003119, 0.003056], source: "Table 5.2"}
    com: {value: [0.01, 0.0, -0.64], source: "assumed: 4 cm below the ankle axis, 1 cm forward"}

upper_body:
  # Rigid on the pelvis (the waist joint is held still while walking). com in the pelvis frame.
  torso:
    mass: {value: 3.565, source: "Table 5.1"}
    inertia: {value: [0.076047, 0.069303, 0.018555], source: "Table 5.2"}
    com: {value: [0.0, 0.0, 0.22], source: "assumed: 22 cm above the hips, which puts the robot COM close to the hip (Fig. 6.12)"}
  upper_arm_left:
    mass: {value: 0.372, source: "Table 5.1"}
    inertia: {value: [0.000725, 0.000726, 0.000184], source: "Table 5.2"}
    com: {value: [-0.006, 0.184, 0.454], source: "Fig. 7.9 text: COM (-6, 184, 1134) mm, shifted down by the assumed 0.68 m standing hip height"}
  upper_arm_right:
    mass: {value: 0.372, source: "Table 5.1"}
    inertia: {value: [0.000725, 0.000726, 0.000184], source: "Table 5.2"}
    com: {value: [-0.006, -0.184, 0.454], source: "Fig. 7.9 text: COM (-6, -184, 1134) mm, shifted down by the assumed 0.68 m standing hip height"}
  forearm_left:
    mass: {value: 0.411, source: "Table 5.1"}
    inertia: {value: [0.002315, 0.002329, 0.000125], source: "Table 5.2"}
    com: {value: [0.0, 0.196, 0.209], source: "Fig. 7.9 text: COM (0, 196, 889) mm, shifted down by the assumed 0.68 m standing hip height"}
  forearm_right:
    mass: {value: 0.411, source: "Table 5.1"}
    inertia: {value: [0.002315, 0.002329, 0.000125], source: "Table 5.2"}
    com: {value: [0.0, -0.196, 0.209], source: "Fig. 7.9 text: COM (0, -196, 889) mm, shifted down by the assumed 0.68 m standing hip height"}
  head:
    mass: {value: 0.212, source: "Table 5.1"}
    inertia: {value: [0.000395, 0.000463, 0.000181], source: "Table 5.2"}
    com: {value: [0.0, 0.0, 0.62], source: "assumed: head COM at ~1.30 m on the 1.41 m robot"}

actuators:
  supply_voltage: {value: 14.8, source: "Section 6.2.3: 14.8 V LiPo packs for the leg actuators"}
  models:
    EX-106+:
      stall_torque: {value: 10.9, source: "ROBOTIS EX-106+ datasheet: 10.9 N m at 18.5 V, 7 A (section 6.1.2 quotes ~10 N m holding)"}
      stall_current: {value: 7.0, source: "ROBOTIS EX-106+ datasheet"}
      rated_voltage: {value: 18.5, source: "ROBOTIS EX-106+ datasheet"}
      no_load_speed_rpm: {value: 91.0, source: "ROBOTIS EX-106+ datasheet: 91 rpm at 18.5 V"}
      standby_current: {value: 0.055, source: "ROBOTIS EX-106+ datasheet: 55 mA"}
      range_deg: {value: 251.0, source: "ROBOTIS EX-106+ datasheet: 0-251 deg"}
      resolution_deg: {value: 0.06, source: "ROBOTIS EX-106+ datasheet"}
  # Per leg joint: which servo, how many in parallel, and the gear ratio (joint = servo / ratio).
  joints:
    hip_yaw:     {model: EX-106+, servos: 1, gear_ratio: 1, source: "Section 6.2.2: hip yaw uses a single actuator"}
    hip_roll:    {model: EX-106+, servos: 2, gear_ratio: 3, source: "Section 6.2.2: synchronized dual actuators, 1:3 gears"}
    hip_pitch:   {model: EX-106+, servos: 2, gear_ratio: 3, source: "Section 6.2.2: synchronized dual actuators, 1:3 gears"}
    knee:        {model: EX-106+, servos: 2, gear_ratio: 3, source: "Section 6.2.2: synchronized dual actuators, 1:3 gears"}
    ankle_pitch: {model: EX-106+, servos: 1, gear_ratio: 1, source: "Section 6.2.2: ankle pitch uses a single actuator"}
    ankle_roll:  {model: EX-106+, servos: 1, gear_ratio: 1, source: "Section 6.2.2: ankle roll uses a single actuator"}

servo_map:
  # Which Dynamixel servo drives which joint. The dissertation gives no IDs, mounting directions or
  # horn offsets: every number here is an assumption to be replaced by the real robot's values.
  #   id: Dynamixel ID; direction: +1 if increasing servo ticks turn the joint the Table 2.1 positive
  #   way; offset_deg: the servo's angle from its centre tick when the joint is at 0 [deg at the
  #   servo]; model (optional): defaults to the joint's actuators.joints model.
  #   servo angle = offset_deg + direction * gear_ratio * joint angle   (gear_ratio: actuators.joints)
  # The two servos of a dual joint face each other on the joint axis, so their directions are
  # opposite. The left leg is the right leg turned about z: directions flip for the x- and y-axis
  # joints, not for hip yaw. The offsets centre each joint's range in the servo's 251 deg (hip
  # pitch -62..20 deg and the knee 0..82 deg need 246 deg at the servo through 1:3: their offsets
  # are +/-63 and +/-123 deg).
  source: "assumed: IDs 1-9 right leg, 11-19 left leg; directions and offsets assumed (the dissertation gives none)"
  bus: {protocol: 1, baud: 1000000, source: "ROBOTIS EX-106+ e-manual: Protocol 1.0; 1 Mbps assumed (its fastest baud rate)"}
  stand_speed_rpm: 10      # servo speed limit while moving to the stand pose at power-up [rpm at the servo]
  walk_speed_rpm: null     # speed limit while walking: null = the servo's maximum (Moving Speed 0)
  # Control-table values written to every servo at each bring-up and read back (the bridge refuses
  # to start, naming the servo and the item, if one does not stick). Items by their e-manual name in
  # snake_case, raw register units. Compliance and Torque Limit are RAM: reset at every power-up.
  registers:
    return_delay_time:     {value: 0,    source: "EX-106+ e-manual, Return Delay Time (5): factory 250 (500 us) waits out every reply; 0 (EEPROM, written only when it differs)"}
    cw_compliance_margin:  {value: 1,    source: "EX-106+ e-manual, Compliance Margin (26): factory 1 tick"}
    ccw_compliance_margin: {value: 1,    source: "EX-106+ e-manual, Compliance Margin (27): factory 1 tick"}
    cw_compliance_slope:   {value: 16,   source: "docs/physics.md: at the factory 32 the single-servo ankle rolls let the body ring after every step in the MuJoCo model; 16 (an e-manual step value) is what it walks with"}
    ccw_compliance_slope:  {value: 16,   source: "docs/physics.md, as cw_compliance_slope"}
    torque_limit:          {value: 1023, source: "EX-106+ e-manual, Torque Limit (34): full torque; also undoes an alarm shutdown's 0 left from before this power-up"}
  legs:
    right:
      hip_yaw:     [{id: 1, direction: 1, offset_deg: 0}]
      hip_roll:    [{id: 2, direction: 1, offset_deg: 0}, {id: 3, direction: -1, offset_deg: 0}]
      hip_pitch:   [{id: 4, direction: 1, offset_deg: 63}, {id: 5, direction: -1, offset_deg: -63}]
      knee:        [{id: 6, direction: 1, offset_deg: -123}, {id: 7, direction: -1, offset_deg: 123}]
      ankle_pitch: [{id: 8, direction: 1, offset_deg: 0}]
      ankle_roll:  [{id: 9, direction: 1, offset_deg: 0}]
    left:
      hip_yaw:     [{id: 11, direction: 1, offset_deg: 0}]
      hip_roll:    [{id: 12, direction: -1, offset_deg: 0}, {id: 13, direction: 1, offset_deg: 0}]
      hip_pitch:   [{id: 14, direction: -1, offset_deg: -63}, {id: 15, direction: 1, offset_deg: 63}]
      knee:        [{id: 16, direction: -1, offset_deg: 123}, {id: 17, direction: 1, offset_deg: -123}]
      ankle_pitch: [{id: 18, direction: -1, offset_deg: 0}]
      ankle_roll:  [{id: 19, direction: -1, offset_deg: 0}]
