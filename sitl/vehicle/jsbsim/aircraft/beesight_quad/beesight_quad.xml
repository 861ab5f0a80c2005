<?xml version="1.0"?>
<!--
  beesight's SITL quadcopter: a 1 kg X-frame quad (250-class arms, 0.17 m), rotors as four
  body-frame external forces at the motor positions and one external moment for the rotors'
  drag torque about the body z axis. Motor dynamics, the flight controller and the mixer run
  in Python (sitl/vehicle.py); JSBSim integrates the 6-DOF rigid body, gravity, drag and
  ground contact. Structural frame: x aft, y right, z up (metres here).
-->
<fdm_config name="beesight_quad" version="2.0" release="BETA">
  <fileheader>
    <author>beesight</author>
    <description>Quadcopter for SITL: rotors as external forces</description>
  </fileheader>

  <metrics>
    <wingarea unit="M2">0.1</wingarea>
    <wingspan unit="M">0.48</wingspan>
    <chord unit="M">0.2</chord>
    <htailarea unit="M2">0</htailarea>
    <htailarm unit="M">0</htailarm>
    <vtailarea unit="M2">0</vtailarea>
    <vtailarm unit="M">0</vtailarm>
    <location name="AERORP" unit="M"><x>0</x><y>0</y><z>0</z></location>
    <location name="EYEPOINT" unit="M"><x>0</x><y>0</y><z>0</z></location>
    <location name="VRP" unit="M"><x>0</x><y>0</y><z>0</z></location>
  </metrics>

  <mass_balance>
    <ixx unit="KG*M2">0.010</ixx>
    <iyy unit="KG*M2">0.010</iyy>
    <izz unit="KG*M2">0.018</izz>
    <emptywt unit="KG">1.0</emptywt>
    <location name="CG" unit="M"><x>0</x><y>0</y><z>0</z></location>
  </mass_balance>

  <ground_reactions>
    <contact type="STRUCTURE" name="LEG_FRONT_LEFT">
      <location unit="M"><x>-0.12</x><y>-0.12</y><z>-0.08</z></location>
      <static_friction>0.8</static_friction>
      <dynamic_friction>0.6</dynamic_friction>
      <spring_coeff unit="N/M">1500</spring_coeff>
      <damping_coeff unit="N/M/SEC">60</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEG_FRONT_RIGHT">
      <location unit="M"><x>-0.12</x><y>0.12</y><z>-0.08</z></location>
      <static_friction>0.8</static_friction>
      <dynamic_friction>0.6</dynamic_friction>
      <spring_coeff unit="N/M">1500</spring_coeff>
      <damping_coeff unit="N/M/SEC">60</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEG_REAR_LEFT">
      <location unit="M"><x>0.12</x><y>-0.12</y><z>-0.08</z></location>
      <static_friction>0.8</static_friction>
      <dynamic_friction>0.6</dynamic_friction>
      <spring_coeff unit="N/M">1500</spring_coeff>
      <damping_coeff unit="N/M/SEC">60</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEG_REAR_RIGHT">
      <location unit="M"><x>0.12</x><y>0.12</y><z>-0.08</z></location>
      <static_friction>0.8</static_friction>
      <dynamic_friction>0.6</dynamic_friction>
      <spring_coeff unit="N/M">1500</spring_coeff>
      <damping_coeff unit="N/M/SEC">60</damping_coeff>
    </contact>
  </ground_reactions>

  <external_reactions>
    <!-- motor order as ArduCopter's X frame: 1 front-right (CCW), 2 rear-left (CCW),
         3 front-left (CW), 4 rear-right (CW) -->
    <force name="rotor1" frame="BODY">
      <location unit="M"><x>-0.120</x><y>0.120</y><z>0</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <force name="rotor2" frame="BODY">
      <location unit="M"><x>0.120</x><y>-0.120</y><z>0</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <force name="rotor3" frame="BODY">
      <location unit="M"><x>-0.120</x><y>-0.120</y><z>0</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <force name="rotor4" frame="BODY">
      <location unit="M"><x>0.120</x><y>0.120</y><z>0</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <moment name="rotor_torque" frame="BODY">
      <direction><x>0</x><y>0</y><z>1</z></direction>
    </moment>
  </external_reactions>

  <aerodynamics>
    <!-- bluff-body drag, Cd * S = 0.1 m^2 against the airflow, and rotational damping -->
    <axis name="DRAG">
      <function name="aero/force/drag">
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <value>1.0</value>
        </product>
      </function>
    </axis>
    <axis name="ROLL">
      <function name="aero/moment/roll_damping">
        <product><property>velocities/p-aero-rad_sec</property><value>-0.003</value></product>
      </function>
    </axis>
    <axis name="PITCH">
      <function name="aero/moment/pitch_damping">
        <product><property>velocities/q-aero-rad_sec</property><value>-0.003</value></product>
      </function>
    </axis>
    <axis name="YAW">
      <function name="aero/moment/yaw_damping">
        <product><property>velocities/r-aero-rad_sec</property><value>-0.003</value></product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
