# The default show: the source model's three displays (dragon, UESTC logo, firework),
# flown by one fleet of 900 drones on stock ArduPilot. Every key is explained, with the
# source of its default, in README.md ("show.yaml, key by key").
version: 1
name: uestc-show

site:
  origin: {lat_deg: 30.7503, lon_deg: 103.9306, alt_amsl_m: 500.0}   # UESTC Qingshuihe campus
  heading_deg: 0.0            # the audience looks north, at the show

fleet:
  count: 900                  # or auto: the most points every display holds
  firmware: ardupilot
  drones_per_network: 250     # MAVLink sysids are 8 bits; 251..255 stay for ground stations
  base_port: 14550

launch:
  rows: 30
  cols: 30
  spacing_m: 3.0              # >= sqrt(2) x min separation, so takeoff lines are CAPT-safe
  takeoff_altitude_m: 5.0
  takeoff_layer_m: 2.0
  takeoff_layers: 2
  landing: nearest_free       # CAPT-safe straight descent; own_slot needs APF paths home

limits:
  min_separation_m: 1.5       # RTK-positioned show drones; Skybrush's default is 3 m without RTK
  max_speed_h_ms: 10.0
  max_speed_v_ms: 2.0
  max_accel_ms2: 4.0
  max_altitude_m: 150.0
  geofence: {box_m: 400.0, min_altitude_m: 0.0}

formation:
  spacing_m: 2.4              # > sqrt(2) x 1.5 m = 2.13: straight synchronized moves stay >= 1.70 m,
                              # a margin for wind and tracking error (see the memo's wind figures)

displays:
  - name: dragon
    image: shows/images/dragon.png
    operator: auto
    plane: vertical
    viewing_angle_deg: 25
    size_m: 130
    base_altitude_m: 15
    hold_s: 10
  - name: uestc
    image: shows/images/uestc.png
    operator: auto
    plane: vertical
    viewing_angle_deg: 25
    size_m: 130
    base_altitude_m: 15
    hold_s: 10
  - name: firework
    image: shows/images/firework.png
    operator: auto
    plane: vertical
    viewing_angle_deg: 25
    size_m: 130
    base_altitude_m: 15
    hold_s: 10

choreography:
  objective: squared
  planner: auto
  sample_s: 0.5

timing:
  start_utc: "2026-12-31T20:00:00Z"

mission:
  dialect: ardupilot
  capacity_items: 700
  wp_accel_ms2: 2.5           # ArduPilot WPNAV_ACCEL default, 250 cm/s/s
  acceptance_radius_m: 0.5
  end: land
  lights: {mode: off}

wind: {max_force_ms2: 0.3, gust_s: 3.0, runs: 20, seed: 0, common_fraction: 0.5}   # gusts mostly shared at 2 m

report: {enabled: true, animation: true, animation_fps: 10, animation_seconds: 30, flight_time_s: 1200}

rehearsal: {max_deviation_m: 2.0, arrival_tolerance_m: 1.0}

output: missions
