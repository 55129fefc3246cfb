"""The rerun adapter: the only package that calls ``rr.log``.

- :mod:`sim.rerun.paths`: entity paths and colours, defined once;
- :mod:`sim.rerun.blueprint`: the default viewer layouts;
- :mod:`sim.rerun.static_scene`: the MuJoCo world's static geometry as rerun meshes and primitives;
- :mod:`sim.rerun.video`: the camera frames as AV1/H.264 video or JPEG, encoded off the loop's thread;
- :mod:`sim.rerun.video_reader`: the logged frames decoded back to BGR (tests, benchmarks);
- :mod:`sim.rerun.sinks`: where a recording goes, started with rerun's allocator set;
- :mod:`sim.rerun.rrd_file`: the .rrd written so that a full disk is an error, not a hang;
- :mod:`sim.rerun.loop_logger`: the closed loop's observer (:class:`~sim.rerun.loop_logger.RerunLogger`);
- :mod:`sim.rerun.bench_logger`: the offline benchmark's observer.

Importing this package loads neither rerun nor PyAV: rerun loads when a
recording starts (:func:`sim.rerun.sinks.open_recording`), after its
allocator is configured.
"""
