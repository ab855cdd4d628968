"""Time stepping shared by every model: the BDF stepper and its controller, the recorder of
outputs at exact times, checkpoints."""
