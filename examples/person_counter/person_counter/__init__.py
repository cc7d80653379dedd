"""An example user package: one physpose node, registered as an entry point (see pyproject.toml)."""

from person_counter.node import PersonCounter, PersonCounterParams, count_people

__all__ = ["PersonCounter", "PersonCounterParams", "count_people"]
