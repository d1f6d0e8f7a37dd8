"""Analysis stages: the PIV stream of one video -> the groups of its result file.

:data:`STAGES` lists the stages in the order they run (a stage may use the results of
those before it: ``context.results[name]``).  Adding a stage is one new module with a
:class:`Stage` class and its :class:`StageResult`, and one line in :data:`STAGES`
(docs/architecture.md shows an example).
"""

from granpiv.analysis.stages.base import (
    PairBlock,
    PairStage,
    RunContext,
    Stage,
    StageResult,
    attribute,
    dataset,
    datasets_named,
)
from granpiv.analysis.stages.contact import ContactScan, scan_contact
from granpiv.analysis.stages.decay import DecayResult, DecayStage
from granpiv.analysis.stages.distributions import DistributionsResult, DistributionsStage
from granpiv.analysis.stages.energy import EnergyResult, EnergyStage
from granpiv.analysis.stages.geometry import ClusterSpeeds, GeometryResult, GeometryStage
from granpiv.analysis.stages.jamming import JammingResult, JammingStage
from granpiv.analysis.stages.montage import MontageResult, MontageStage

#: the stages of ``granpiv analyze``, in order (each writes one group of the result)
STAGES: list[type] = [
    EnergyStage,
    GeometryStage,
    JammingStage,
    DecayStage,
    DistributionsStage,
    MontageStage,
]

__all__ = [
    "STAGES",
    "ClusterSpeeds",
    "ContactScan",
    "DecayResult",
    "DecayStage",
    "DistributionsResult",
    "DistributionsStage",
    "EnergyResult",
    "EnergyStage",
    "GeometryResult",
    "GeometryStage",
    "JammingResult",
    "JammingStage",
    "MontageResult",
    "MontageStage",
    "PairBlock",
    "PairStage",
    "RunContext",
    "Stage",
    "StageResult",
    "attribute",
    "dataset",
    "datasets_named",
    "scan_contact",
]
