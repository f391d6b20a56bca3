"""What a figure must look like to fit: every text inside the figure, and the figure title,
panel titles, axis labels, footnotes and legends clear of each other; on a heat map, each
cell's annotation inside its own cell (so clear of its neighbours'). Window extents of the
drawn artists, Agg backend."""

from __future__ import annotations

#: Pixels a text may stick out of the figure or into another (anti-aliasing, rounding).
SLACK = 1.0


def _extent(artist, renderer):
    box = artist.get_window_extent(renderer)
    return box if box.width > 0 and box.height > 0 else None


def _drawn(fig, renderer):
    """(name, window extent) of what must lie inside the figure: each visible panel with
    its drawn tick labels, titles, axis labels and texts (its tight box), and the figure's
    own texts and legends."""
    out = [(f"panel {k}", ax.get_tightbbox(renderer)) for k, ax in enumerate(fig.axes)]
    out = [(n, b) for (n, b), ax in zip(out, fig.axes, strict=True) if ax.get_visible()]
    out += [(f"text {t.get_text()[:40]!r}", _extent(t, renderer)) for t in fig.texts]
    out += [(f"figure legend {k}", _extent(g, renderer)) for k, g in enumerate(fig.legends)]
    return [(n, b) for n, b in out if b is not None and b.width > 0 and b.height > 0]


def _labels(fig):
    """(name, artist, its panel or None) of the figure's title, footnotes, panel titles, axis
    labels and legends."""
    out = []
    if fig._suptitle is not None and fig._suptitle.get_text().strip():
        out.append(("figure title", fig._suptitle, None))
    out += [
        (f"figure text {t.get_text()[:30]!r}", t, None)
        for t in fig.texts
        if t.get_text().strip() and t is not fig._suptitle
    ]
    out += [(f"figure legend {k}", leg, None) for k, leg in enumerate(fig.legends)]
    for k, ax in enumerate(fig.axes):
        if not ax.get_visible():
            continue
        for where in ("left", "center", "right"):
            title = ax.get_title(loc=where)
            if title.strip():
                artist = {"left": ax._left_title, "center": ax.title, "right": ax._right_title}
                out.append((f"axes {k} title {title[:30]!r}", artist[where], ax))
        for name, lab in (("x label", ax.xaxis.label), ("y label", ax.yaxis.label)):
            if lab.get_visible() and lab.get_text().strip():
                out.append((f"axes {k} {name} {lab.get_text()[:30]!r}", lab, ax))
        if ax.get_legend() is not None:
            out.append((f"axes {k} legend", ax.get_legend(), ax))
    return out


def layout_problems(fig) -> list[str]:
    """Texts that leave the figure and titles, labels, footnotes or legends that overlap."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    frame = fig.bbox
    problems = []
    for name, box in _drawn(fig, renderer):
        if (
            box.x0 < frame.x0 - SLACK
            or box.y0 < frame.y0 - SLACK
            or box.x1 > frame.x1 + SLACK
            or box.y1 > frame.y1 + SLACK
        ):
            problems.append(f"{name} leaves the figure: {tuple(round(v) for v in box.extents)}")
    labels = [(name, _extent(a, renderer), ax) for name, a, ax in _labels(fig)]
    labels = [(n, b, ax) for n, b, ax in labels if b is not None]
    for i, (na, a, _) in enumerate(labels):
        for nb, b, _ in labels[i + 1 :]:
            if _overlap(a, b):
                problems.append(f"{na} overlaps {nb}")
    panels = [(k, ax) for k, ax in enumerate(fig.axes) if ax.get_visible()]
    for name, box, own in labels:  # a label over another panel's plotting area
        for k, ax in panels:
            if ax is not own and _overlap(box, ax.bbox):
                problems.append(f"{name} overlaps panel {k}")
    return problems


def _overlap(a, b) -> bool:
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return w > SLACK and h > SLACK


def cell_text_problems(fig) -> list[str]:
    """Cell annotations of the heat-map panels (texts placed in data coordinates on a panel
    with an image) that leave their cell, the unit square around their integer position, or
    overlap another annotation."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    problems = []
    for k, ax in enumerate(fig.axes):
        if not ax.get_visible() or not ax.images:
            continue
        placed = []
        for t in ax.texts:
            if t.get_transform() != ax.transData or not t.get_text().strip():
                continue
            x, y = t.get_position()
            box = _extent(t, renderer)
            if box is None:
                continue
            name = f"panel {k} cell ({x:g}, {y:g}) text {t.get_text()!r}"
            (x0, y0), (x1, y1) = ax.transData.transform([(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)])
            if (
                box.x0 < min(x0, x1) - SLACK
                or box.x1 > max(x0, x1) + SLACK
                or box.y0 < min(y0, y1) - SLACK
                or box.y1 > max(y0, y1) + SLACK
            ):
                problems.append(
                    f"{name} leaves its cell: text {box.width:.0f} x {box.height:.0f} px, "
                    f"cell {abs(x1 - x0):.0f} x {abs(y1 - y0):.0f} px"
                )
            placed.append((name, box))
        for i, (na, a) in enumerate(placed):
            problems += [f"{na} overlaps {nb}" for nb, b in placed[i + 1 :] if _overlap(a, b)]
    return problems
