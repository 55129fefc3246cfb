"""The MuJoCo world, closed-loop runner, rerun adapter and the ``uavtrack`` CLI."""
