"""The Python flavour: pythonfmu slaves generic over a variable table, and their binary shim.

:mod:`.fmi2` is the FMI 2.0 binding (pythonfmu's Fmi2Slave); ``fmi2_shim.c`` the C shim that
stands in front of pythonfmu's binary in every Python FMU.
"""
