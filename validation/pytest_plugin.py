"""The shadecheck pytest plugin (registered through the ``pytest11`` entry point).

The fixture ``shadecheck_compare`` judges an image against a reference with the same
comparison, tolerances and attribution as ``shadecheck validate``, and fails the test with
the metrics in the message::

    def test_phong(shadecheck_compare):
        result = shadecheck.render(scene, engine="raster", shading="phong")
        shadecheck_compare(result, reference=scene)            # the ray-traced reference
        shadecheck_compare(result.image, reference="ref.exr")  # or an EXR / image / array
        shadecheck_compare(result)                             # or a stored baseline (below)

    @pytest.mark.shadecheck(fail=0.02, failpercent=1.0)        # per-test tolerances
    def test_gouraud(shadecheck_compare): ...

    @pytest.mark.shadecheck(profile="threejs-phong")           # judged as three.js computes
    def test_threejs(shadecheck_compare): ...                  # (or profile= on the call)

Options: ``--shadecheck-baseline DIR`` (baselines ``DIR/<test>.exr`` for calls without a
reference, and the reference store for scene references), ``--shadecheck-generate`` (write
missing baselines, leave existing ones), ``--shadecheck-update`` (rewrite only the baselines
that fail, and stale scene references), ``--shadecheck-results DIR`` (test, reference and
diff images of each failure), ``--shadecheck-report DIR`` (an HTML summary of every
comparison of the session, through the same report code as ``validate``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from shadecheck.validation.engines import DEFAULT_STORE

MARKER = "shadecheck"
TOLERANCE_KEYS = ("fail", "failpercent", "hardfail", "flip", "nonnegative")
MARKER_KEYS = TOLERANCE_KEYS + ("profile",)


def pytest_addoption(parser):
    group = parser.getgroup("shadecheck", "shadecheck image comparisons")
    group.addoption("--shadecheck-baseline", metavar="DIR", default=None,
                    help="folder of baseline EXRs (and of the reference store for scene references)")
    group.addoption("--shadecheck-generate", action="store_true",
                    help="write missing baselines (existing ones are left alone)")
    group.addoption("--shadecheck-update", action="store_true",
                    help="rewrite the baselines that fail (and stale scene references)")
    group.addoption("--shadecheck-results", metavar="DIR", default=None,
                    help="write test, reference and diff images of every failing comparison here")
    group.addoption("--shadecheck-report", metavar="DIR", default=None,
                    help="write an HTML summary (index.html, summary.json) of every comparison")
    group.addoption("--shadecheck-store", metavar="DIR", default=None,
                    help="reference store for scene references (default: BASELINE/references, else pytest's cache)")
    parser.addini("shadecheck_baseline", "default for --shadecheck-baseline", default=None)
    parser.addini("shadecheck_store", "default for --shadecheck-store", default=None)


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        f"{MARKER}(fail=, failpercent=, hardfail=, flip=, nonnegative=, profile=): per-test tolerances and "
        "pipeline profile for the shadecheck_compare fixture")
    config.stash[_SESSION_KEY] = _Session(config)


@dataclass
class _Session:
    """What the plugin keeps over a test session."""

    config: object
    records: list = field(default_factory=list)  # validation.suite.runner.TaskResult, for the HTML summary
    report_index: Path | None = None
    store_origin: str = ""
    _store: Path | None = None

    def option(self, name):
        return self.config.getoption(name)

    @property
    def baseline_dir(self) -> Path | None:
        value = self.option("shadecheck_baseline") or self.config.getini("shadecheck_baseline")
        return Path(value) if value else None

    def store_root(self) -> Path:
        """Where scene references are kept: ``--shadecheck-store``, else ``BASELINE/references``,
        else pytest's cache folder, else (``-p no:cacheprovider``) a temporary folder for this
        session — said in the terminal summary and the report."""
        if self._store is None:
            configured = self.option("shadecheck_store") or self.config.getini("shadecheck_store")
            if configured:
                self._store, self.store_origin = Path(configured), "--shadecheck-store"
            elif self.baseline_dir is not None:
                self._store, self.store_origin = self.baseline_dir / DEFAULT_STORE, "the baseline folder"
            elif getattr(self.config, "cache", None) is not None:
                self._store, self.store_origin = Path(self.config.cache.mkdir("shadecheck-references")), "pytest's cache"
            else:
                import tempfile

                self._store = Path(tempfile.mkdtemp(prefix="shadecheck-references-"))
                self.store_origin = "a temporary folder (no cache provider; set --shadecheck-store to keep them)"
        return self._store


_SESSION_KEY = pytest.StashKey[_Session]()


def pytest_sessionfinish(session, exitstatus):
    state = session.config.stash.get(_SESSION_KEY, None)
    target = session.config.getoption("shadecheck_report", None)
    if state is None or not target or not state.records:
        return
    from shadecheck.validation.tools import write_report

    notes = [f"scene references: {state._store} ({state.store_origin})"] if state._store is not None else []
    state.report_index = write_report(target, state.records, title="shadecheck: pytest comparisons", notes=notes)


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    # Runs after pytest_sessionfinish wrote the report (the terminal reporter prints its
    # summary at the end of its own sessionfinish wrapper).
    state = config.stash.get(_SESSION_KEY, None)
    if state is not None and state._store is not None:
        terminalreporter.write_line(f"shadecheck references: {state._store} ({state.store_origin})")
    if state is not None and state.report_index is not None:
        terminalreporter.write_line(f"shadecheck report: {state.report_index}")


def _test_name(nodeid: str) -> str:
    """``tests/test_x.py::test_y[a-1]`` → ``test_x.test_y[a-1]`` made safe as a file name."""
    path, _, rest = nodeid.partition("::")
    stem = Path(path).stem
    return re.sub(r"[^A-Za-z0-9._\[\]-]", "_", f"{stem}.{rest.replace('::', '.')}")


class ShadecheckCompare:
    """The callable the ``shadecheck_compare`` fixture returns (one per test)."""

    def __init__(self, request, state: _Session):
        self.request = request
        self.state = state
        self.name = _test_name(request.node.nodeid)
        self.calls = 0
        marker = request.node.get_closest_marker(MARKER)
        self.marker_tolerances = dict(marker.kwargs) if marker else {}
        unknown = set(self.marker_tolerances) - set(MARKER_KEYS)
        if unknown:
            raise TypeError(f"@pytest.mark.{MARKER}: unknown tolerance(s) {', '.join(sorted(unknown))} "
                                    f"(expected: {', '.join(MARKER_KEYS)})")
        self.marker_profile = self.marker_tolerances.pop("profile", None)
        _check_profile(self.marker_profile, f"@pytest.mark.{MARKER}(profile=...)")

    def __call__(self, image_or_exr, reference=None, *, name: str | None = None, scene=None,
                 shading: str | None = None, engine: str | None = None, raster: dict | None = None,
                 profile: str | None = None, **tolerances):
        """Compare and fail the test (with the metrics) unless it passes; return the ComparisonResult.

        Parameters
        ----------
        image_or_exr : RenderResult, RenderImage, EXR path or (H, W, 3) array
        reference : Scene, scene name or ``.toml`` path (the ray-traced reference, like for
            like), or RenderResult / RenderImage / EXR path / array; None: the stored baseline.
        name : str, optional
            Baseline name (default: the test's name, numbered after its first comparison).
        scene : Scene, optional
            Its ``[validation]`` table sets tolerances when the reference is not a scene.
        shading, engine : str, optional
            Default: read from a RenderResult (labels, mode defaults, attribution wording).
        raster : dict, optional
            Pipeline conventions over the scene's ``[raster]`` table (name → value, every
            convention of ``scenes/conventions.py`` ``CONVENTIONS``) when the reference is a scene; they
            override the profile's.
        profile : str, optional
            A pipeline profile (``shadecheck profiles``) replacing the scene's ``[raster]`` conventions
            when the reference is a scene (default: the marker's ``profile``, else the scene's own).
        **tolerances
            ``fail``, ``failpercent``, ``hardfail``, ``flip``, ``nonnegative`` (over the marker's).
        """
        from shadecheck import RenderResult
        from shadecheck.validation.api import JudgeRequest
        from shadecheck.validation.tools import image_inputs

        unknown = set(tolerances) - set(TOLERANCE_KEYS)
        if unknown:
            raise TypeError(f"shadecheck_compare: unknown tolerance(s) {', '.join(sorted(unknown))} "
                            f"(expected: {', '.join(TOLERANCE_KEYS)})")
        _check_profile(profile, "shadecheck_compare(profile=...)")
        given_profile = profile
        profile = profile or self.marker_profile  # the marker's applies to scene references only
        self.calls += 1
        label = name or (self.name if self.calls == 1 else f"{self.name}-{self.calls}")
        label = re.sub(r"[^A-Za-z0-9._\[\]-]", "_", label)
        if isinstance(image_or_exr, RenderResult):
            engine = engine or image_or_exr.engine
            shading = shading or (image_or_exr.settings or {}).get("shading")
        test = image_inputs(image_or_exr, "test")
        overrides = {**self.marker_tolerances, **tolerances}
        from shadecheck.validation.api import as_scene

        scene_ref = as_scene(reference) if reference is not None else None
        if given_profile is not None and scene_ref is None:
            raise TypeError(f"shadecheck_compare: profile {given_profile!r} applies when the reference is a scene "
                            "(a scene name, .toml path or Scene), not an image or a baseline")
        if scene_ref is not None:
            raster = {**({"profile": profile} if profile else {}), **(raster or {})}
            if raster:
                scene_ref = scene_ref.with_overrides(raster=raster)
            judgement = self._against_scene(test, scene_ref, JudgeRequest(
                shading=shading, tolerances=overrides or None, store=self.state.store_root(),
                update=bool(self.state.option("shadecheck_update")), labels={"test_name": label, "engine": engine}))
            result, ref_image, records = judgement.comparison, judgement.reference, judgement.records
            scene = scene_ref
        elif reference is None:
            outcome = self._against_baseline(test, scene, shading, overrides, engine, label)
            if outcome is None:
                return None  # a baseline was generated
            result, ref_image, records = outcome
        else:
            from shadecheck.validation.tools import compare_images

            ref = image_inputs(reference, "reference")
            result = compare_images(test, ref, scene=scene, shading=shading, tolerances=overrides or None,
                             labels={"test_name": label, "engine": engine, "shading": shading})
            ref_image, records = ref.image, []
        self._record(label, result, (test.image, ref_image), records, engine=engine, shading=shading)
        if not result.verdict_passed:
            self._fail(label, result, test.image, ref_image)
        return result

    def _against_scene(self, test, scene, request):
        from shadecheck.validation.api import compare_detailed

        return compare_detailed(test, scene, request)

    def _against_baseline(self, test, scene, shading, overrides, engine, label):
        from shadecheck.validation.tools import compare_images, image_inputs, write_exr

        base = self.state.baseline_dir
        if base is None:
            pytest.fail("shadecheck_compare without a reference needs a baseline folder: "
                        "pass --shadecheck-baseline DIR (or set shadecheck_baseline in the ini file)", pytrace=False)
        path = base / f"{label}.exr"
        meta = {**test.metadata, "baseline": label, "layers": test.has_layers}
        if not path.is_file():
            if self.state.option("shadecheck_generate") or self.state.option("shadecheck_update"):
                write_exr(path, test.image, meta)
                self._note(f"shadecheck: generated baseline {path}")
                return None
            pytest.fail(f"shadecheck: baseline {path} is missing; run with --shadecheck-generate to write it",
                        pytrace=False)
        ref = image_inputs(path, "baseline")
        result = compare_images(test, ref, scene=scene, shading=shading, tolerances=overrides or None,
                         reference_has_shadows=False,
                         labels={"test_name": label, "engine": engine, "shading": shading, "reference": str(path)})
        if not result.passed and self.state.option("shadecheck_update"):
            write_exr(path, test.image, meta)
            self._note(f"shadecheck: updated failing baseline {path} ({result.summary()})")
            result.labels["baseline_updated"] = True
            result.passed, result.failures = True, []
        return result, ref.image, []

    def _note(self, line: str) -> None:
        import warnings

        warnings.warn(line, UserWarning, stacklevel=3)

    def _record(self, label, result, images, records, *, engine, shading):
        from shadecheck.validation.tools import comparison_record

        test_image, ref_image = images
        self.state.records.append(comparison_record(
            label, result, engine=engine, shading=shading, test_image=test_image, reference_image=ref_image,
            references=records, description=self.request.node.nodeid))

    def _fail(self, label, result, test_image, ref_image):
        where = ""
        target = self.state.option("shadecheck_results")
        if target:
            from shadecheck.validation.tools import write_failure_images

            where = "\n  images: " + str(write_failure_images(Path(target) / label, result, test_image, ref_image))
        pytest.fail(f"shadecheck: {label}: {result.message()}{where}", pytrace=False)


def _check_profile(profile, where: str) -> None:
    """A profile name that is not one: one clear line listing the names; a saved profile file (``FILE.toml``,
    relative to the working folder) is read once here, a damaged one is one line naming it and the field."""
    from shadecheck.scenes.conventions import PROFILES, unknown_profile

    if isinstance(profile, (str, Path)) and str(profile).lower().endswith(".toml"):
        from shadecheck.validation.api import profiles

        try:
            profiles(str(profile))
        except ValueError as exc:  # SceneError: the file and the field
            raise ValueError(f"{where}: {exc}") from None
        return
    if profile is not None and profile not in PROFILES:
        raise ValueError(f"{where}: {unknown_profile(profile)} or a saved profile file (FILE.toml)")


@pytest.fixture
def shadecheck_compare(request):
    """Compare an image with a reference (scene, EXR, image) or a stored baseline; fail with the metrics."""
    return ShadecheckCompare(request, request.config.stash[_SESSION_KEY])
