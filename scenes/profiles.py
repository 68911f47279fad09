"""The profiles as data for people: each with its description, its conventions and where each rule
comes from (what ``shadecheck profiles`` prints and :func:`shadecheck.profiles` returns).

The profiles themselves are rows of :data:`scenes.conventions.PROFILES`; this module only reads them.
"""

from __future__ import annotations

from shadecheck.scenes.conventions import CONVENTIONS, DEFAULT_PROFILE, EQUATION_CONVENTIONS, PROFILES, unknown_profile


def profile_table(name: str | None = None, *, all_conventions: bool = False) -> dict[str, dict]:
    """Every profile (or only ``name``) as plain data, in the registry's order.

    Parameters
    ----------
    name : str, optional
        One profile's name (default: all of them).
    all_conventions : bool
        List every convention, not only those whose value differs from the textbook's.

    Returns
    -------
    dict
        Profile name → ``{"name", "description", "default", "modes", "conventions"}`` (``modes``: the shading
        modes the pipeline has, the only ones identification tries it in); ``conventions`` maps
        each listed convention's name to ``{"value", "textbook", "differs", "source", "help",
        "equation"}``: its value under the profile, the textbook's, whether they differ, the
        document the profile's rule comes from (``None`` for a textbook value), the convention's help
        line and whether it belongs to the illumination equation (the truth follows it) rather than to
        how a rasterizer evaluates it.

    Raises
    ------
    KeyError
        ``name`` is not a profile (the message lists the names).
    """
    if name is not None and name not in PROFILES:
        raise KeyError(unknown_profile(name))
    out = {}
    for profile in PROFILES.values():
        if name is not None and profile.name != name:
            continue
        values = profile.values()
        conventions = {}
        for key, c in CONVENTIONS.items():
            differs = values[key] != c.default
            if differs or all_conventions:
                conventions[key] = {"value": values[key], "textbook": c.default, "differs": differs,
                                    "source": profile.sources.get(key) if differs else None, "help": c.help,
                                    "equation": key in EQUATION_CONVENTIONS}
        out[profile.name] = {"name": profile.name, "description": profile.description,
                             "default": profile.name == DEFAULT_PROFILE, "modes": list(profile.modes),
                             "conventions": conventions}
    return out


def saved_profile_table(saved, *, all_conventions: bool = False) -> dict[str, dict]:
    """A saved profile file (:class:`scenes.profile_files.SavedProfile`) as :func:`profile_table` shows a
    profile, with its ``base``, ``file`` and ``evidence``: each convention the file sets has the source
    ``saved profile (fingerprint)``, the others the base profile's."""
    base = PROFILES[saved.base]
    values = saved.values()
    conventions = {}
    for key, c in CONVENTIONS.items():
        differs = values[key] != c.default
        if differs or all_conventions or key in saved.conventions:
            source = (f"{saved.path or 'this file'}: set by the fingerprint" if key in saved.conventions
                      else base.sources.get(key) if differs else None)
            conventions[key] = {"value": values[key], "textbook": c.default, "differs": differs, "source": source,
                                "help": c.help, "equation": key in EQUATION_CONVENTIONS}
    return {saved.name: {"name": saved.name, "description": saved.description, "default": False,
                         "modes": list(base.modes),
                         "conventions": conventions, "base": saved.base, "file": str(saved.path),
                         "evidence": list(saved.evidence)}}
