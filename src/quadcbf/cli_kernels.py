"""``quadcbf kernels``: the prebuilt compiled kernels (kernel_bundle.py). ``status`` says whether the package
ships kernels this machine can load; ``build`` packs the current numba cache into a bundle, after loading
(or compiling) the flight kernels every command flies."""

from __future__ import annotations

from pathlib import Path

import click

from quadcbf.kernel_bundle import BUNDLE_DIR


@click.group("kernels", short_help="Prebuilt compiled kernels: status, build.")
def kernels() -> None:
    """numba's compiled kernels, shipped prebuilt so that a fresh install's first flight loads machine code
    instead of compiling it (about 2 minutes). `import quadcbf` unpacks the bundle that fits this numba,
    llvmlite, numpy, Python and CPU; anything else compiles as before."""


@kernels.command("status", short_help="Whether a shipped bundle fits this machine.")
def kernels_status() -> None:
    """Print this machine's key, the shipped bundles and whether one matches."""
    from quadcbf.kernel_bundle import status

    for line in status():
        click.echo(line)


@kernels.command("build", short_help="Pack the current kernel cache into a bundle.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help=f"Folder to write the bundle and its manifest into [default: {BUNDLE_DIR}, where "
                   "`import quadcbf` looks].")
@click.option("--warm/--no-warm", default=True, show_default=True,
              help="First load or compile the flight kernels (a logged flight, a metrics-only one, the batch).")
def kernels_build(out_dir: Path | None, warm: bool) -> None:
    """Pack every current kernel in numba's cache beside the sources into a bundle for this machine (run the
    test suite and `quadcbf bench --quick` first to include the kernels they compile)."""
    from quadcbf.cli import _fail
    from quadcbf.kernel_bundle import build, manifest_of

    if warm:
        from quadcbf.campaigns.chunk import warm_up

        click.echo(f"loaded or compiled the flight kernels in {warm_up():.1f} s", err=True)
    try:
        bundle = build(out_dir or BUNDLE_DIR)
    except (ValueError, OSError) as exc:
        _fail(str(exc))
    click.echo(f"wrote {bundle} ({bundle.stat().st_size / 1e6:.1f} MB) and {manifest_of(bundle).name}")
