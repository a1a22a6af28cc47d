"""Fault injection and survival (issue 13): the catalogue (catalogue.py), the injector the loop's parts consult at
their periods (inject.py) and the campaign behind ``ptz-twin faults`` (campaign.py). See docs/faults.md."""
from twin.faults.catalogue import Fault, fault_from_table, fault_kinds, make_fault, register_fault

__all__ = ["Fault", "fault_from_table", "fault_kinds", "make_fault", "register_fault"]
