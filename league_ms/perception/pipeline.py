"""One object that turns images into a `SceneEstimate`: detect -> fuse per frame -> filter.

This is the entry point for the real-robot loop (`league_ms.real`): build a `Perceiver` from a
`PerceptionConfig`, feed it frames from any `FrameSource`, and `require()` the task's objects
before syncing them into the simulator.
"""

from __future__ import annotations

from collections.abc import Iterable

from numpy.typing import NDArray

from league_ms.perception.config import PerceptionConfig
from league_ms.perception.detector import FrameDetections, TagDetector
from league_ms.perception.filtering import SceneEstimate, TemporalFilter
from league_ms.perception.objects import FrameEstimate, estimate_frame
from league_ms.perception.sources import FrameSource


class Perceiver:
    """Detects the configured tags and estimates object poses and drawer joints."""

    def __init__(self, config: PerceptionConfig) -> None:
        self.config = config
        self.detector = TagDetector(config.camera, config.tag_sizes, config.detector)

    def detect(self, image: NDArray) -> FrameDetections:
        return self.detector.detect(image)

    def observe(self, image: NDArray) -> FrameEstimate:
        """One frame's per-object estimates (no temporal filtering). With `detector.deblur`, a
        frame where some configured object is not found is looked at again with its motion blur
        undone around the tags seen (`TagDetector.detect_deblurred`)."""
        c = self.config
        detections = self.detect(image)
        estimate = estimate_frame(detections, c.objects, c.drawers, c.fusion, c.support)
        if c.detector.deblur and estimate.missing:
            # only the missing objects' tags are refined and posed again in the deconvolved
            # regions: the found objects keep their first-pass tags
            wanted = {t for o in c.objects if o.name in estimate.missing for t in o.tag_ids}
            wanted |= {d.tag.tag_id for d in c.drawers if d.name in estimate.missing}
            again = self.detector.detect_deblurred(detections, wanted)
            if again is not None and again.detections != detections.detections:
                estimate = estimate_frame(again, c.objects, c.drawers, c.fusion, c.support)
        return estimate

    def new_filter(self) -> TemporalFilter:
        c = self.config
        return TemporalFilter(c.object_names, c.drawer_names, c.filter)

    def perceive(self, images: Iterable[NDArray]) -> SceneEstimate:
        """Filter the estimates of several frames of a static scene (window = config.filter)."""
        filt = self.new_filter()
        for image in images:
            filt.update(self.observe(image))
        return filt.estimate()

    def perceive_source(self, source: FrameSource, n_frames: int | None = None) -> SceneEstimate:
        """Grab `n_frames` (default: the filter window) frames from `source` and `perceive`."""
        n = self.config.filter.window if n_frames is None else n_frames
        return self.perceive(source.read().image for _ in range(n))
