#!/usr/bin/env python3
"""Closed-loop success against the number of demonstrations, as an SVG chart (Python stdlib only).

    bench/plot_success_vs_data.py assets/policies/success_vs_data.json assets/policies/success_vs_data.svg

The JSON is {"title": str, "episodes": int (closed-loop episodes per point), "series": [{"name": str,
"colour": "#rrggbb", "points": [{"demonstrations": int, "full": int, "grasp": int, "label": str}]}],
"target_percent": float (optional: a dashed line, e.g. the issue's 92 %)}. Each series is drawn as full-task
success (solid) and grasp success (dotted) in percent of the episodes, on a log2 axis of demonstrations.
"""
import json
import math
import sys

W, H = 760, 440
LEFT, RIGHT, TOP, BOTTOM = 70, 230, 50, 60


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    with open(sys.argv[1]) as f:
        spec = json.load(f)
    episodes = spec["episodes"]
    xs = [p["demonstrations"] for s in spec["series"] for p in s["points"]]
    lo = 2 ** math.floor(math.log2(min(xs)))
    hi = 2 ** math.ceil(math.log2(max(xs)))
    plot_w, plot_h = W - LEFT - RIGHT, H - TOP - BOTTOM

    def px(n):
        return LEFT + plot_w * (math.log2(n) - math.log2(lo)) / (math.log2(hi) - math.log2(lo))

    def py(percent):
        return TOP + plot_h * (1 - percent / 100.0)

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
           f'<rect width="{W}" height="{H}" fill="white"/>',
           f'<text x="{LEFT}" y="24" font-size="15">{spec["title"]}</text>']
    for percent in range(0, 101, 20):
        y = py(percent)
        out.append(f'<line x1="{LEFT}" y1="{y:.1f}" x2="{LEFT + plot_w}" y2="{y:.1f}" stroke="#e6e6e6"/>')
        out.append(f'<text x="{LEFT - 8}" y="{y + 4:.1f}" text-anchor="end" fill="#555">{percent} %</text>')
    n = lo
    while n <= hi:
        x = px(n)
        out.append(f'<line x1="{x:.1f}" y1="{TOP}" x2="{x:.1f}" y2="{TOP + plot_h}" stroke="#f0f0f0"/>')
        out.append(f'<text x="{x:.1f}" y="{TOP + plot_h + 18}" text-anchor="middle" fill="#555">{n}</text>')
        n *= 2
    out.append(f'<text x="{LEFT + plot_w / 2:.1f}" y="{H - 18}" text-anchor="middle">demonstrations trained on '
               f'(train split, log scale)</text>')
    out.append(f'<text x="18" y="{TOP + plot_h / 2:.1f}" transform="rotate(-90 18 {TOP + plot_h / 2:.1f})" '
               f'text-anchor="middle">success on {episodes} fresh episodes</text>')
    out.append(f'<rect x="{LEFT}" y="{TOP}" width="{plot_w}" height="{plot_h}" fill="none" stroke="#999"/>')
    if "target_percent" in spec:
        y = py(spec["target_percent"])
        out.append(f'<line x1="{LEFT}" y1="{y:.1f}" x2="{LEFT + plot_w}" y2="{y:.1f}" stroke="#c0392b" '
                   f'stroke-dasharray="6 4"/>')
        out.append(f'<text x="{LEFT + plot_w - 4}" y="{y - 5:.1f}" text-anchor="end" fill="#c0392b">target '
                   f'{spec["target_percent"]:g} % full task</text>')
    legend_y = TOP + 10
    for s in spec["series"]:
        c = s["colour"]
        pts = sorted(s["points"], key=lambda p: p["demonstrations"])
        for key, dash in (("full", ""), ("grasp", ' stroke-dasharray="2 3"')):
            path = " ".join(f'{px(p["demonstrations"]):.1f},{py(100.0 * p[key] / episodes):.1f}' for p in pts)
            out.append(f'<polyline points="{path}" fill="none" stroke="{c}" stroke-width="2"{dash}/>')
        previous = None
        for p in pts:
            x, y = px(p["demonstrations"]), py(100.0 * p["full"] / episodes)
            near_floor = y > TOP + plot_h - 30  # no room below the point: both labels go above it
            out.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="4" fill="{c}"/>')
            if p["full"] != previous:  # a plateau's repeated count would overprint its neighbour's
                out.append(f'<text x="{x + 6:.1f}" y="{y - 6:.1f}" fill="{c}">{p["full"]}/{episodes}</text>')
            previous = p["full"]
            if p.get("label"):
                label_y = y - 20 if near_floor else y + 14
                out.append(f'<text x="{x + 6:.1f}" y="{label_y:.1f}" fill="#777" font-size="10">{p["label"]}</text>')
        out.append(f'<line x1="{W - RIGHT + 15}" y1="{legend_y}" x2="{W - RIGHT + 40}" y2="{legend_y}" stroke="{c}" '
                   f'stroke-width="2"/>')
        out.append(f'<text x="{W - RIGHT + 46}" y="{legend_y + 4}">{s["name"]}</text>')
        legend_y += 20
    out.append(f'<text x="{W - RIGHT + 15}" y="{legend_y + 4}" fill="#555">solid: full task</text>')
    out.append(f'<text x="{W - RIGHT + 15}" y="{legend_y + 20}" fill="#555">dotted: grasp</text>')
    out.append("</svg>")
    with open(sys.argv[2], "w") as f:
        f.write("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
