<?xml version="1.0" encoding="UTF-8"?>
<!-- twomr's least-privilege SROS2 policy, written by twomr security policy from twomr_control/contracts/interfaces.py (twomr_msgs_docs/security.md) -->
<!-- written for: real time, not recording, measurement odom; params config/paper_uturn.yaml -->
<policy version="0.2.0">
  <enclaves>
    <enclave path="/twomr/plant_node">
      <profiles>
        <profile ns="/" node="plant_node">
          <topics publish="ALLOW">
            <topic>/applied_voltages</topic>
            <topic>/diagnostics</topic>
            <topic>/ground_truth/odom</topic>
            <topic>/joint_states</topic>
            <topic>/odom</topic>
            <topic>/parameter_events</topic>
            <topic>/rosout</topic>
            <topic>/tf</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/wheel_voltages</topic>
          </topics>
          <services reply="ALLOW">
            <service>/plant_node/describe_parameters</service>
            <service>/plant_node/get_parameter_types</service>
            <service>/plant_node/get_parameters</service>
            <service>/plant_node/get_type_description</service>
            <service>/plant_node/list_parameters</service>
            <service>/plant_node/set_parameters</service>
            <service>/plant_node/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/twomr/trajectory_node">
      <profiles>
        <profile ns="/" node="trajectory_node">
          <topics publish="ALLOW">
            <topic>/cmd_vel</topic>
            <topic>/parameter_events</topic>
            <topic>/rosout</topic>
          </topics>
          <services reply="ALLOW">
            <service>/trajectory_node/describe_parameters</service>
            <service>/trajectory_node/get_parameter_types</service>
            <service>/trajectory_node/get_parameters</service>
            <service>/trajectory_node/get_type_description</service>
            <service>/trajectory_node/list_parameters</service>
            <service>/trajectory_node/set_parameters</service>
            <service>/trajectory_node/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/twomr/controller_node">
      <profiles>
        <profile ns="/" node="controller_node">
          <topics publish="ALLOW">
            <topic>/controller_node/error</topic>
            <topic>/controller_node/gain</topic>
            <topic>/controller_node/reference</topic>
            <topic>/controller_node/sigma</topic>
            <topic>/controller_node/status</topic>
            <topic>/controller_node/u</topic>
            <topic>/controller_node/u_eq</topic>
            <topic>/controller_node/u_sw</topic>
            <topic>/diagnostics</topic>
            <topic>/parameter_events</topic>
            <topic>/rosout</topic>
            <topic>/wheel_voltages</topic>
            <topic>/wheel_voltages_stamped</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/cmd_vel</topic>
            <topic>/odom</topic>
          </topics>
          <services reply="ALLOW">
            <service>/controller_node/describe_parameters</service>
            <service>/controller_node/get_parameter_types</service>
            <service>/controller_node/get_parameters</service>
            <service>/controller_node/get_type_description</service>
            <service>/controller_node/list_parameters</service>
            <service>/controller_node/set_parameters</service>
            <service>/controller_node/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/twomr/managed_controller_node">
      <profiles>
        <profile ns="/" node="controller_node">
          <topics publish="ALLOW">
            <topic>/controller_node/error</topic>
            <topic>/controller_node/gain</topic>
            <topic>/controller_node/reference</topic>
            <topic>/controller_node/sigma</topic>
            <topic>/controller_node/status</topic>
            <topic>/controller_node/transition_event</topic>
            <topic>/controller_node/u</topic>
            <topic>/controller_node/u_eq</topic>
            <topic>/controller_node/u_sw</topic>
            <topic>/diagnostics</topic>
            <topic>/parameter_events</topic>
            <topic>/rosout</topic>
            <topic>/wheel_voltages</topic>
            <topic>/wheel_voltages_stamped</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/cmd_vel</topic>
            <topic>/odom</topic>
          </topics>
          <services reply="ALLOW">
            <service>/controller_node/change_state</service>
            <service>/controller_node/describe_parameters</service>
            <service>/controller_node/get_available_states</service>
            <service>/controller_node/get_available_transitions</service>
            <service>/controller_node/get_parameter_types</service>
            <service>/controller_node/get_parameters</service>
            <service>/controller_node/get_state</service>
            <service>/controller_node/get_transition_graph</service>
            <service>/controller_node/get_type_description</service>
            <service>/controller_node/list_parameters</service>
            <service>/controller_node/set_parameters</service>
            <service>/controller_node/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/twomr/twomr_bringup">
      <profiles>
        <profile ns="/" node="twomr_bringup">
          <topics publish="ALLOW">
            <topic>/parameter_events</topic>
            <topic>/rosout</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/cmd_vel</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/twomr/twomr_check_driver">
      <profiles>
        <profile ns="/" node="twomr_check_driver">
          <topics publish="ALLOW">
            <topic>/parameter_events</topic>
            <topic>/rosout</topic>
            <topic>/wheel_voltages</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/applied_voltages</topic>
            <topic>/odom</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
