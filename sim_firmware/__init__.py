"""sim_firmware package."""
