"""The model benchmark's report: one table and the ratios between rows."""
from typing import List, Optional

#: The measured columns, in the table's order, and their titles.
TITLES = dict(
    params='params M',
    train='train s',
    train_amp='train amp s',
    infer='infer s',
    cached='cached s',
    peak_train='peak train MiB',
    peak_infer='peak infer MiB')


def depth_only(joint: dict, results: List[dict]) -> Optional[dict]:
    """The result of a joint config's depth-only config (``_det`` left out
    of its name, e.g. ``bevformer_det_synthetic`` -> ``bevformer_synthetic``)
    at the same size, or None."""
    name = joint['name'].replace('_det', '', 1)
    same = [r for r in results if r['size'] == joint['size']]
    return next((r for r in same if r['name'] == name), None)


def report(results: List[dict], device: str) -> str:
    """The results as a table and each encoder's cost over camera-only.

    Args:
        results (list[dict]): :func:`~.model_step.measure_model`'s results
            with ``size``, ``variant`` and ``name`` added; a camera-only
            result per size.
        device (str): The device they were measured on.

    Returns:
        str: The table (a ``-`` where a result lacks a column), then each
        row's ratios over camera-only fusion of its size, mixed precision
        over float32, and each joint config over its depth-only config.
    """
    keys = [k for k in TITLES if any(k in r for r in results)]

    def cell(r, k, fmt='15.3f'):
        return f'{r[k]:{fmt}}' if k in r else f'{"-":>15}'

    width = max(len(r['name']) for r in results)
    rows = [
        f'device: {device}, {results[0].get("clock", "wall")} time, one '
        f'sample = {results[0]["cameras"]} cameras',
        f'{"size":>9} {"variant":>{width}} ' + ' '.join(f'{TITLES[k]:>15}'
                                                        for k in keys)
    ]
    for r in results:
        rows.append(f'{r["size"]:>9} {r["name"]:>{width}} ' +
                    ' '.join(cell(r, k) for k in keys))
    rows.append('over camera-only fusion (cached: with the history cache):')
    for r in results:
        cam = next(c for c in results
                   if c['size'] == r['size'] and c['variant'] == 'camera-only')
        if r is cam:
            continue
        # the cached inference against camera-only's (it has no history)
        base = {k: cam.get('infer' if k == 'cached' else k) for k in keys}
        ratios = [
            f'{k} x{r[k] / max(base[k], 1e-9):.2f}' for k in keys
            if k in r and k != 'params'
        ]
        if 'cached' in r:
            ratios.append(f'cache saves x{r["infer"] / r["cached"]:.2f}')
        rows.append(f'{r["size"]:>9} {r["name"]:>{width}} ' +
                    '  '.join(ratios))
    amp = [r for r in results if 'train_amp' in r]
    if amp:
        rows.append('mixed precision over float32, the same step in '
                    f'interleaved rounds ({amp[0]["amp"]}):')
    for r in amp:
        rows.append(f'{r["size"]:>9} {r["name"]:>{width}} train '
                    f'x{r["train"] / max(r["train_amp"], 1e-9):.2f} faster')
    joint = [(r, depth_only(r, results)) for r in results
             if r.get('detection')]
    if any(d for _, d in joint):
        rows.append('joint depth + detection over the same model without '
                    'its det_head:')
    for r, d in joint:
        if d is not None:
            ratios = [
                f'{k} x{r[k] / max(d[k], 1e-9):.2f}' for k in keys
                if k in r and k in d
            ]
            rows.append(f'{r["size"]:>9} {r["name"]:>{width}} ' +
                        '  '.join(ratios) + f'  (over {d["name"]})')
    return '\n'.join(rows)


def profile_sections(results: List[dict]) -> List[str]:
    """The profiler tables of the results, each under a title line (the
    ``profile`` entries are taken out of the results)."""
    return [
        f'\n{r["size"]} {r["name"]} {what}, top operators by self '
        f'time:\n{table}' for r in results
        for what, table in r.pop('profile', {}).items()
    ]
