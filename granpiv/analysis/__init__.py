"""granpiv.analysis: the science on arrays (energy, geometry, jamming, decay, distributions,
fits), the analyze settings (:mod:`granpiv.analysis.settings`) and the stages that apply them
to a run (:mod:`granpiv.analysis.stages`), a finished result read back through them
(:func:`granpiv.analysis.results.read_result`); see docs/architecture.md."""

from granpiv._lazy import lazy_exports

_EXPORTS = {
    "AnalysisSettings": "granpiv.analysis.settings",
    "SECTIONS": "granpiv.analysis.settings",
    "STAGES": "granpiv.analysis.stages",
    "Results": "granpiv.analysis.results",
    "RunContext": "granpiv.analysis.stages",
    "Stage": "granpiv.analysis.stages",
    "StageResult": "granpiv.analysis.stages",
    "read_result": "granpiv.analysis.results",
    "summary": "granpiv.analysis.results",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
