"""The framework proper: the session that runs a robot, its control loop, arbitration, the
supervisor of behaviour tasks and the observer protocol.

Nothing here imports numpy, pymunk, pyserial or orjson, even indirectly: what needs them
(the simulator, the serial link, the trace writer) is imported where a run asks for it.
"""
