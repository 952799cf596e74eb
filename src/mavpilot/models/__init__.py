"""Plant models as data: vehicle files and their loader."""

from mavpilot.models.vehicle_file import (
    TransferFunction,
    VehicleConfig,
    VehicleFileError,
    load_vehicle,
)

__all__ = ["TransferFunction", "VehicleConfig", "VehicleFileError", "load_vehicle"]
