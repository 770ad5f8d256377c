"""``study augment`` (pictures of an augmentation on a real DMC frame) and ``study bench augment``."""

from __future__ import annotations

import dataclasses
import json

import click
import yaml

from agent.errors import ConfigError

# The parameter each op calls its strength, for --strength.
STRENGTH_FIELDS = ("strength", "pad", "degrees", "size")


def parse_strength_option(text: str):
    """``"8"`` -> 8, ``"0:16"`` -> [0, 16], ``"2.5"`` -> 2.5."""
    parts = text.split(":")
    if len(parts) > 2 or not all(parts):
        raise click.BadParameter(f"expected a number or a range LO:HI; got {text!r}", param_hint="--strength")
    values = [yaml.safe_load(p) for p in parts]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        raise click.BadParameter(f"expected numbers; got {text!r}", param_hint="--strength")
    return values[0] if len(values) == 1 else values


def op_spec(op: str, params: tuple[str, ...], strength: str | None, diversity: str | None) -> dict:
    """The augmentation spec from the command-line options (``--param`` values are YAML)."""
    from agent.augment import AUGMENTATIONS, PAPER_ABBREVIATIONS

    spec: dict = {"name": PAPER_ABBREVIATIONS.get(op, op)}
    for item in params:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise click.BadParameter(f"expected KEY=VALUE; got {item!r}", param_hint="--param")
        spec[key] = yaml.safe_load(value)
    if spec["name"] not in AUGMENTATIONS:
        return spec  # build() reports the unknown name with the valid ones
    fields = [f.name for f in dataclasses.fields(AUGMENTATIONS[spec["name"]])]
    if strength is not None:
        declared = AUGMENTATIONS[spec["name"]].strength_param  # a plugin op's, whatever it calls it
        name = declared if declared in fields else next((f for f in STRENGTH_FIELDS if f in fields), None)
        if name is None:
            raise ConfigError(f"--strength: {spec['name']} has no strength; its parameters: {', '.join(fields) or '(none)'}")
        spec[name] = parse_strength_option(strength)
    if diversity is not None:
        if "diversity" not in fields:
            raise ConfigError(f"--diversity: {spec['name']} has no spatial diversity D; "
                              "ops with one: pad_resize_hd, crop_shift_hd, translate_hd")
        spec["diversity"] = None if diversity in ("unlimited", "null", "none") else int(diversity)
    return spec


def _title(spec: dict, task: str) -> str:
    """``Rand PR (pad 8) on Walker Run``; a fusion names its members by the paper's abbreviations
    (``CycAug of PC+PR, interval_steps 10000``), not as the nested mappings its spec holds."""
    from agent.augment.vocabulary import abbreviation, title
    from study.reports.labels import task_title

    def short(value) -> str:
        if isinstance(value, dict):
            return abbreviation(value)
        if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            return "+".join(abbreviation(v) for v in value)
        return f"{value:g}" if isinstance(value, float) else str(value)

    rest = {k: v for k, v in spec.items() if k != "name" and v is not False}  # flags only when set
    members = rest.pop("ops", None)
    parts = ([f"of {short(members)}"] if members else []) + [f"{k} {short(v)}" for k, v in rest.items()]
    return f"{title(spec['name'])} ({', '.join(parts)}) on {task_title(task)}" if parts else \
        f"{title(spec['name'])} on {task_title(task)}"


@click.command("augment")
@click.option("--op", "op_name", default=None, help="Augmentation name (or paper abbreviation PC, PR, CS, Tr, Ro, Co).")
@click.option("--param", "params", multiple=True, metavar="KEY=VALUE",
              help="An op parameter, value in YAML (e.g. diversity=4, ops=[pad_crop, rand_pr]); repeatable.")
@click.option("--strength", default=None, metavar="S|LO:HI",
              help="The op's strength (pixels, degrees or fraction): fixed S or a range LO:HI.")
@click.option("--diversity", default=None, metavar="D|unlimited", help="Spatial diversity D of an -HD op.")
@click.option("--task", default="cartpole_balance", show_default=True, help="DMC task to render: its short name (cup_catch) or the suite's (ball_in_cup_catch).")
@click.option("--n", "n", default=8, show_default=True, type=click.IntRange(1, 64), help="Number of augmented samples.")
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of the task and of the augmentation generator.")
@click.option("--size", default=84, show_default=True, type=click.IntRange(8, 512), help="Frame size in pixels.")
@click.option("--one-batch", is_flag=True,
              help="Augment the N copies as one batch (diversity inside a batch) instead of one call each.")
@click.option("--out", "out", default=None, type=click.Path(dir_okay=False), help="PNG file to write.")
@click.option("--list", "list_ops", is_flag=True, help="List every augmentation with its parameters and exit.")
@click.option("--plugin", "plugins", multiple=True, metavar="MODULE",
              help="A module of your own whose ops to use (e.g. my_lab.ops, found in the current folder or on "
                   "sys.path); importing it runs its code. Repeatable.")
def augment_command(op_name, params, strength, diversity, task, n, seed, size, one_batch, out, list_ops, plugins):
    """Render a real DMC frame and N augmented samples of it (the paper's Rand PR illustration)."""
    from agent.plugin_identity import check_module_name
    from agent.plugins import load, locate

    for module in plugins:
        load(locate(check_module_name(module, "--plugin"), ["."]))
    if list_ops:
        from agent.augment import AUGMENTATIONS, PAPER_ABBREVIATIONS, describe

        abbreviation = {v: k for k, v in PAPER_ABBREVIATIONS.items()}
        for name in AUGMENTATIONS:
            cls = AUGMENTATIONS[name]
            paper = f" ({abbreviation[name]})" if name in abbreviation else ""
            click.echo(f"{name}{paper}: {(cls.__doc__ or '').strip().splitlines()[0]}")
            for field, default, doc in describe(cls):
                click.echo(f"    {field} = {default!r}: {doc}")
        return
    for value, flag in ((op_name, "--op"), (out, "--out")):
        if value is None:
            raise click.UsageError(f"missing option {flag} (or give --list)")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    import torch

    from agent import envs
    from agent.augment import build
    from study.reports.illustrate import draw_augmentations, render_frame

    task = envs.short_name(task)  # the suite's name (ball_in_cup_catch) too; titles print the short one
    spec = op_spec(op_name, params, strength, diversity)
    op = build(spec, where="--op/--param", seed=seed)
    frame = render_frame(task, seed=seed, size=size)
    if op.name == "multi_view":  # several cameras side by side (CARLA-style); here copies of the one view
        frame = np.concatenate([frame] * op.views, axis=1)
    cols = min(n + 1, 9)
    aspect = frame.shape[1] / frame.shape[0]
    fig = plt.figure(figsize=(1.3 * cols * aspect, 1.45 * -(-(n + 1) // cols) + 0.3))
    draw_augmentations(fig, frame, op, n, torch.Generator().manual_seed(seed), title=_title(op.spec(), task),
                       one_batch=one_batch)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    click.echo(f"wrote {out}")


@click.command("augment")
@click.option("--device", default="cpu", show_default=True, help="Device to time on (cpu, cuda, cuda:1, ...).")
@click.option("--batch", "batches", multiple=True, type=click.IntRange(1), default=(256, 512), show_default=True,
              help="Batch size; repeatable.")
@click.option("--repeats", default=5, show_default=True, type=click.IntRange(1), help="Timed calls per figure (median reported).")
@click.option("--dtype", "dtypes", multiple=True, type=click.Choice(["uint8", "float32"]), default=("uint8", "float32"),
              show_default=True, help="Input dtype; repeatable.")
@click.option("--op", "only", multiple=True, help="Time only this bench entry (see the table's op column); repeatable.")
@click.option("--no-naive", is_flag=True, help="Skip the naive per-sample versions (much faster).")
@click.option("--frame", default="9,84,84", show_default=True, help="Observation shape C,H,W (H = W).")
@click.option("--kernels", type=click.Choice(["native", "torch"]), default="native", show_default=True,
              help="CPU resampling kernels: the compiled ones where they apply (agent/augment/native.py), or torch's only.")
@click.option("--reuse-memory", is_flag=True,
              help="Keep freed memory for reuse, as CPU training runs do (SpeedConfig.reuse_cpu_memory); "
                   "default: glibc's behaviour, every big output new memory.")
@click.option("--json", "as_json", is_flag=True, help="Print the rows as JSON instead of a table.")
def bench_augment_command(device, batches, repeats, dtypes, only, no_naive, frame, kernels, reuse_memory, as_json):
    """Median time per call of every op and scheme next to a naive version and DrQ-v2's random shift (yardstick)."""
    from agent.augment.bench import BENCH_SPECS, run_bench

    specs = BENCH_SPECS
    if only:
        unknown = [o for o in only if o not in BENCH_SPECS]
        if unknown:
            raise click.BadParameter(f"unknown entry {unknown[0]!r}; valid: {', '.join(BENCH_SPECS)}", param_hint="--op")
        specs = {k: BENCH_SPECS[k] for k in only}
    try:
        shape = tuple(int(v) for v in frame.split(","))
        assert len(shape) == 3 and shape[1] == shape[2]
    except (ValueError, AssertionError):
        raise click.BadParameter(f"expected C,H,W with H = W; got {frame!r}", param_hint="--frame") from None
    def progress(r: dict) -> None:  # to stderr, so that --json output stays clean
        click.echo(f"  {r['batch']} {r['dtype']} {r['op']}: {r['ms']:.1f} ms "
                   f"({r['vs_yardstick']:.2f} x yardstick {r['yardstick_ms']:.1f} ms)", err=True)

    rows = run_bench(batches, device=device, repeats=repeats, dtypes=dtypes, specs=specs, naive=not no_naive,
                     frame=shape, kernels=kernels, reuse_memory=reuse_memory, progress=progress)
    if as_json:
        click.echo(json.dumps(rows, indent=1))
        return
    from rich.console import Console
    from rich.table import Table

    load = max(r["loadavg_1min"] for r in rows)
    table = Table(title=f"augmentation time per call (median of {repeats}), ({frame}) frames, {device}, "
                        f"{rows[0]['threads']} threads, load average up to {load:.1f}, {rows[0]['kernels']} kernels, "
                        f"{rows[0]['memory']} memory; yardstick = DrQ-v2 grid-sample random shift on float32")
    for col in ("batch", "dtype", "op", "ms", "naive ms", "naive/ms", "yardstick ms", "ms/yardstick"):
        table.add_column(col, justify="left" if col in ("dtype", "op") else "right")

    def fmt(v, spec):
        return "-" if v is None else format(v, spec)

    for r in rows:
        table.add_row(str(r["batch"]), r["dtype"], r["op"], fmt(r["ms"], ".1f"), fmt(r["naive_ms"], ".1f"),
                      fmt(r["speedup"], ".1f"), fmt(r["yardstick_ms"], ".1f"), fmt(r["vs_yardstick"], ".2f"))
    Console(width=120).print(table)


COMMANDS: list = [augment_command]
BENCH_COMMANDS: list = [bench_augment_command]
