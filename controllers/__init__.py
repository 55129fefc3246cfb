"""Pure control: PID, vehicle cascade, gimbal and chase controllers (no MuJoCo)."""
