"""The simulated world: vehicle plants, ground contact, sensors and wind.

Modules: :mod:`sitl.truth` (TruthState), :mod:`sitl.heli_plant`,
:mod:`sitl.elevon_plant`, :mod:`sitl.sensors`, :mod:`sitl.wind`,
:mod:`sitl.world` (plant + wind + sensors on one clock). Import them
directly; this package imports nothing so ``import sitl`` stays cheap.
"""
