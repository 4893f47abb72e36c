<?xml version="1.0"?>
<!-- A planet that makes JSBSim's round, rotating earth indistinguishable from the flat, non-rotating,
     uniform-gravity earth of docs/conventions.md for the few-km trajectories of
     tests/test_jsbsim_single.py: a sphere of radius 1e10 ft (3.048e9 m, ~480 earth radii), no rotation
     (earth frame = inertial frame, no Coriolis or centripetal terms), no J2, and GM chosen so that the
     point-mass gravity GM / r^2 equals g0 = 9.80665 m/s^2 at 20 000 m above its surface, the start
     altitude of the comparison. Over a 5 km altitude change g varies by 2 dh / r = 3e-6 (relative),
     and 1 km of horizontal travel tilts the vertical by 3e-7 rad. -->
<planet name="flat_earth">
  <equatorial_radius unit="FT"> 1.0e10 </equatorial_radius>
  <polar_radius unit="FT"> 1.0e10 </polar_radius>
  <rotation_rate unit="RAD/SEC"> 0.0 </rotation_rate>
  <!-- GM = g0 (R + 20 km)^2 = 32.17404855643044 ft/s^2 * (1e10 ft + 65616.79790026 ft)^2 -->
  <GM unit="FT3/SEC2"> 3.2174470789424071e+21 </GM>
  <J2> 0.0 </J2>
</planet>
