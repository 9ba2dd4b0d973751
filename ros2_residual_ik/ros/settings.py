"""The node's settings as one typed, frozen object, built from the parameter table
(``parameters.py``) so that each name is written down once: ``service.queue_size`` is
``settings.service.queue_size``, and ``trajectory.*`` is the core's PlanningSettings.

Also the check of the parameters a file sets: a name that neither the table, the solver,
the robot model nor ROS knows is reported with the nearest known one.
"""
from __future__ import annotations

from dataclasses import field, fields, make_dataclass

from ..errors import nearest
from ..model import config
from ..motion.planning import PlanningSettings
from . import parameters

_TYPES = {bool: bool, int: int, float: float, str: str}


def _group_class(name: str, specs: list):
    """A frozen dataclass with one field per spec, named after the last dotted part."""
    return make_dataclass(
        name, [(s.name.split(".")[-1], _TYPES.get(type(s.default), object),
                field(default=s.default)) for s in specs], frozen=True)


def _tree(specs) -> dict:
    top, groups = [], {}
    for spec in specs:
        if "." in spec.name:
            groups.setdefault(spec.name.split(".")[0], []).append(spec)
        else:
            top.append(spec)
    return {"top": top, "groups": groups}


_SPECS = _tree(parameters.NODE_PARAMETERS + parameters.INTERFACE_PARAMETERS)
_GROUPS = {g: _group_class(f"{g.title()}Settings", specs)
           for g, specs in _SPECS["groups"].items()}
NodeSettings = make_dataclass(
    "NodeSettings",
    [(s.name, _TYPES.get(type(s.default), object), field(default=s.default))
     for s in _SPECS["top"]]
    + [(g, cls, field(default_factory=cls)) for g, cls in _GROUPS.items()]
    + [("trajectory", PlanningSettings, field(default_factory=PlanningSettings)),
       ("fixed_frame_names", list, field(default_factory=list)),
       ("fixed_frame_poses", list, field(default_factory=list))],
    frozen=True)
NodeSettings.__doc__ = ("The residual_ik node's settings, one field (or group) per "
                        "parameter of ros/parameters.py.")


def node_settings(values: dict) -> NodeSettings:
    """The settings of ``values`` (parameter name -> value); absent names keep their
    table default."""
    groups = {g: cls(**{s.name.split(".")[-1]: values[s.name]
                        for s in _SPECS["groups"][g] if s.name in values})
              for g, cls in _GROUPS.items()}
    top = {s.name: values[s.name] for s in _SPECS["top"] if s.name in values}
    trajectory = PlanningSettings(**{f.name: values[f"trajectory.{f.name}"]
                                     for f in fields(PlanningSettings)
                                     if f"trajectory.{f.name}" in values})
    return NodeSettings(**top, **groups, trajectory=trajectory,
                        fixed_frame_names=values.get("fixed_frames.names", []),
                        fixed_frame_poses=values.get("fixed_frames.poses", []))


def unknown_parameters(names) -> dict:
    """The parameter ``names`` nothing reads (neither the node's table, the solver, the
    robot model nor ROS itself), each with the nearest known name or None."""
    known = config.known_keys()
    return {name: nearest(name, known) for name in names
            if name not in known and not name.startswith(config.OPEN_PREFIXES)}
