"""The simulation engine: the plant, its integrator, the offline loop and the batch twin.

``plant`` (true dynamics and sensors), ``integrator`` (RK4), ``jit`` (the
optional compiled stepper of the same functions), ``simulator`` (one run,
the ideal path), ``batch`` (many runs at once, equal to ``simulator``) and
``timeseries`` (the run's columns and CSV files).  Pure: numpy and the
standard library.
"""
