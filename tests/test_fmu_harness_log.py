"""The tests' importer keeps each instance's log its own: fmpy's native logger proxy holds one Python
logger per process, so without a dispatch every message of every instance went to the last one made."""

from __future__ import annotations

from fmpy.fmi1 import FMICallException
import pytest

from fmu_harness import Instance


def test_two_instances_each_get_their_own_messages(fmu_build) -> None:
    with Instance(fmu_build("HydraulicBrake"), name="plant", logging_on=True) as plant, \
            Instance(fmu_build("BrakeController"), name="controller", logging_on=True) as ctrl:
        with pytest.raises(FMICallException):
            plant.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)  # not initialized
        with pytest.raises(FMICallException):
            ctrl.set(Ts=-1.0)  # a value outside its range
        plant_errors, ctrl_errors = plant.log.errors(), ctrl.log.errors()
        assert len(plant_errors) == 1 and "fmi2DoStep" in plant_errors[0], plant_errors
        assert len(ctrl_errors) == 1 and "Ts" in ctrl_errors[0], ctrl_errors
