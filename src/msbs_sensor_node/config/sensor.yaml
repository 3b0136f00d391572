# Default ROS parameters of sensor_node (msbs_sensor_node). Units SI; reasoning in docs/sensor.md.
# Start with: sensor_node --ros-args --params-file <install>/share/msbs_sensor_node/config/sensor.yaml
# These equal msbs_core.sensor.SensorParams() (checked by test/test_sensor_config.py).
/**:
  ros__parameters:
    # control period of the loop [s] (read-only; must equal the plant's step)
    control_period: 0.0005
    # CCD pixel pitch [m] (0 = no position quantization)
    pixel_size: 7.0e-6
    # optical magnification, image/object size [-]: effective pitch 7 um / 0.5 = 14 um
    optical_magnification: 0.5
    # std of the Gaussian position noise per end [m]
    position_noise_std: 3.0e-6
    # constant offsets of the measured end positions [m]
    position_bias:
      front: 0.0
      rear: 0.0
    # field of view in object space [m]: 4096 px x 14 um = 57.3 mm, centred, rounded in
    field_of_view:
      min: -0.028
      max: 0.028
    # line period [s] (2 kHz = one sample per control step), integer multiple of control_period
    sample_period: 0.0005
    # output delay [sensor samples] (exposure of line k is read out during line k+1)
    latency_samples: 1
    # std of the Gaussian current noise per coil pair [A]
    current_noise_std: 0.005
    # current ADC resolution [bits] (0 = ideal) and full bipolar span [A]: 40 A / 2^16 = 0.61 mA
    current_adc_bits: 16
    current_range: 40.0
    # probability a measurement is dropped: still published, every flag invalid [-]
    dropout_probability: 0.0
    # stuck-at faults per channel: mode off | hold | fixed, start_time [s], value [m or A]
    stuck_at:
      z_front: {mode: 'off', start_time: 0.0, value: 0.0}
      z_rear: {mode: 'off', start_time: 0.0, value: 0.0}
      current_front: {mode: 'off', start_time: 0.0, value: 0.0}
      current_rear: {mode: 'off', start_time: 0.0, value: 0.0}
    # seed of the random streams [-]
    seed: 0
