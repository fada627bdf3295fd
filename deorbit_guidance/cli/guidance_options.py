"""The guidance's command-line options, defined once for `deorbit solve` and `deorbit sim` (and
`deorbit opportunities`), so the same flag means the same setting with the same choices wherever
a plan is asked for."""
from __future__ import annotations

from deorbit_guidance.config import (
    GRAVITY_CHOICES,
    METHOD_CHOICES,
    MODE_CHOICES,
    OPPORTUNITY_CHOICES,
    SEQUENCE_CHOICES,
)
from deorbit_guidance.constants import PROFILES, SITES, VEHICLES, Site
from deorbit_guidance.errors import UsageError
from deorbit_guidance.targets import SET_NAMES

from .options import parse_floats


def add_guidance_options(p, *, solver: bool = True) -> None:
    """Vehicle, site, targets, sequence, profile, pass, gravity model; with `solver` also the
    mode and the optimal guidance's method. Bad values exit 2 (argparse choices) or raise
    UsageError where they are read (site_of, GuidanceConfig's own checks)."""
    p.add_argument("--vehicle", default="shuttle-oms", choices=sorted(VEHICLES), help="vehicle (default shuttle-oms)")
    p.add_argument("--site", metavar="LAT,LON",
                   help=f"landing site, degrees, or a name ({', '.join(SITES)}; default ksc)")
    p.add_argument("--targets", default="set3", choices=SET_NAMES, help="EI target set (default set3)")
    p.add_argument("--sequence", default="CBC", choices=SEQUENCE_CHOICES, help="burn sequence (default CBC)")
    p.add_argument("--profile", default="standard", choices=sorted(PROFILES),
                   help="conventions: standard (default) or thesis")
    p.add_argument("--opportunity", metavar="POLICY",
                   help="which pass over the site (guidance.opportunity): " + OPPORTUNITY_CHOICES
                        + " (default: the profile's; `deorbit opportunities` lists them)")
    p.add_argument("--guidance-gravity", default="kepler", choices=GRAVITY_CHOICES,
                   help="the guidance's gravity model: kepler (default) or j2 (J2-aware plans)")
    if solver:
        p.add_argument("--mode", default="optimal", choices=MODE_CHOICES,
                       help="guidance: optimal (default) or shuttle (Tempelman 1973 targeting, target line)")
        p.add_argument("--method", default="indirect", choices=METHOD_CHOICES,
                       help="optimal guidance's solver: indirect shooting (default) or convex (SOCP, Pinson 2016)")


def site_of(text: str | None) -> Site:
    """--site: a name of constants.SITES or LAT,LON in degrees; KSC when not given."""
    if not text:
        return SITES["ksc"]
    if text in SITES:
        return SITES[text]
    try:
        lat, lon = parse_floats(text, 2, "--site")
    except UsageError:
        raise UsageError(f"--site needs LAT,LON in degrees (two finite numbers) or a site name "
                         f"({', '.join(SITES)}), got {text!r}") from None
    return Site("custom", lat, lon)
