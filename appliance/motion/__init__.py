"""Motion planning core: FSM, CPG, Fourier trajectories, safety limits, plant model.

Pure and deterministic: no clocks, threads or I/O. The motion process and the simulator feed
it measured angles once per control tick and put its limited commands on the bus.
"""
