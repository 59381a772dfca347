//! The heat maps of `csm models` (hand-written SVG): rows the particles, columns phi, cells
//! coloured by band.

use std::collections::BTreeSet;
use std::fmt::Write as _;

use csm_models::Quantity;

use super::compare::{BANDS, Comparison, Row, Rung, Verdict};
use super::data::{Key, Particle};

const BAND_COLOURS: [&str; 3] = ["#a6d96a", "#fee08b", "#f46d43"];
const UNDEFINED_COLOUR: &str = "#d9d9d9";

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn band_of(rel: f64) -> usize {
    BANDS.iter().take_while(|&&e| rel.abs() >= e).count()
}

/// The signed percentage of a cell's label.
pub(super) fn percent(rel: f64) -> String {
    let p = 100.0 * rel;
    if p.abs() < 10.0 {
        format!("{p:+.2} %")
    } else if p.abs() < 100.0 {
        format!("{p:+.1} %")
    } else {
        format!("{p:+.0} %")
    }
}

fn text(svg: &mut String, x: f64, y: f64, size: u32, anchor: &str, body: &str) {
    let _ = writeln!(
        svg,
        r#"<text x="{x:.1}" y="{y:.1}" font-family="sans-serif" font-size="{size}" text-anchor="{anchor}">{}</text>"#,
        xml_escape(body)
    );
}

fn rect(svg: &mut String, x: f64, y: f64, w: f64, h: f64, fill: &str, dashed: bool) {
    let dash = if dashed {
        r#" stroke="black" stroke-width="1.5" stroke-dasharray="4,3""#
    } else {
        r##" stroke="#ffffff" stroke-width="1""##
    };
    let _ = writeln!(
        svg,
        r#"<rect x="{x:.1}" y="{y:.1}" width="{w:.1}" height="{h:.1}" fill="{fill}"{dash}/>"#
    );
}

/// Where a heat map's parts go: the particle labels left of the grid, the phi labels above it,
/// the legend below.
struct Layout {
    label_w: f64,
    cell_w: f64,
    cell_h: f64,
    top: f64,
    grid_h: f64,
    width: f64,
    height: f64,
}

impl Layout {
    fn new(columns: usize, rows: usize) -> Self {
        let (label_w, cell_w, cell_h, top) = (130.0, 78.0, 26.0, 64.0);
        let grid_w = cell_w * columns as f64;
        let grid_h = cell_h * rows as f64;
        Layout {
            label_w,
            cell_w,
            cell_h,
            top,
            grid_h,
            width: (label_w + grid_w + 20.0).max(720.0),
            height: top + grid_h + 96.0,
        }
    }
}

/// The heat map of one (rung, quantity).
pub(super) fn heat_map(comparison: &Comparison, rung: Rung, quantity: Quantity) -> Option<String> {
    let rows: Vec<&Row> = comparison
        .rows
        .iter()
        .filter(|r| r.rung == rung && r.quantity == quantity)
        .collect();
    let undefined: Vec<(Particle, Key)> = comparison
        .undefined
        .iter()
        .filter(|u| u.0 == rung && u.1 == quantity)
        .map(|u| (u.2, u.3))
        .collect();
    if rows.is_empty() && undefined.is_empty() {
        return None;
    }
    let particles: BTreeSet<Particle> = rows
        .iter()
        .map(|r| r.particle)
        .chain(undefined.iter().map(|u| u.0))
        .collect();
    let phis: BTreeSet<Key> = rows
        .iter()
        .map(|r| Key(r.phi))
        .chain(undefined.iter().map(|u| u.1))
        .collect();
    let particles: Vec<Particle> = particles.into_iter().collect();
    let phis: Vec<Key> = phis.into_iter().collect();
    let layout = Layout::new(phis.len(), particles.len());
    let mut svg = String::new();
    header(&mut svg, &layout, rung, quantity, &phis);
    grid(&mut svg, &layout, &rows, &undefined, &particles, &phis);
    legend(&mut svg, &layout, rung);
    let _ = writeln!(svg, "</svg>");
    Some(svg)
}

/// The SVG element, the background, the titles and the phi labels of the columns.
fn header(svg: &mut String, layout: &Layout, rung: Rung, quantity: Quantity, phis: &[Key]) {
    let (width, height) = (layout.width, layout.height);
    let _ = writeln!(svg, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}">"#
    );
    rect(svg, 0.0, 0.0, width, height, "#ffffff", false);
    text(
        svg,
        width / 2.0,
        22.0,
        15,
        "middle",
        &format!("{}: {}", rung.title(), quantity.long_name()),
    );
    text(
        svg,
        width / 2.0,
        40.0,
        12,
        "middle",
        "relative error of the model against our precise values, (model − ours)/ours",
    );
    for (j, phi) in phis.iter().enumerate() {
        let x = layout.label_w + layout.cell_w * (j as f64 + 0.5);
        text(
            svg,
            x,
            layout.top - 6.0,
            12,
            "middle",
            &format!("φ = {}", phi.0),
        );
    }
}

/// The particle labels and the cells, with the undecided ones outlined.
fn grid(
    svg: &mut String,
    layout: &Layout,
    rows: &[&Row],
    undefined: &[(Particle, Key)],
    particles: &[Particle],
    phis: &[Key],
) {
    let (label_w, cell_w, cell_h, top) = (layout.label_w, layout.cell_w, layout.cell_h, layout.top);
    // Cells whose verdict is undecided, outlined once the grid is drawn.
    let mut outlines = Vec::new();
    for (i, particle) in particles.iter().enumerate() {
        let y = top + cell_h * i as f64;
        text(
            svg,
            label_w - 8.0,
            y + cell_h / 2.0 + 4.0,
            12,
            "end",
            &particle.label(),
        );
        for (j, phi) in phis.iter().enumerate() {
            let x = label_w + cell_w * j as f64;
            let (cx, cy) = (x + cell_w / 2.0, y + cell_h / 2.0 + 4.0);
            if let Some(r) = rows
                .iter()
                .find(|r| r.particle == *particle && Key(r.phi) == *phi)
            {
                let rel = r.relative_error();
                let band = band_of(rel);
                // The verdict the colour rests on: the 1 % edge for the two lower bands, the
                // 5 % edge for the top one.
                let edge = BANDS[usize::from(band == 2)];
                if r.verdict(edge) == Verdict::Undecided {
                    outlines.push((x, y));
                }
                rect(svg, x, y, cell_w, cell_h, BAND_COLOURS[band], false);
                text(svg, cx, cy, 11, "middle", &percent(rel));
            } else if undefined.contains(&(*particle, *phi)) {
                rect(svg, x, y, cell_w, cell_h, UNDEFINED_COLOUR, false);
                text(svg, cx, cy, 11, "middle", "n/a");
            }
        }
    }
    for (x, y) in outlines {
        rect(
            svg,
            x + 1.5,
            y + 1.5,
            cell_w - 3.0,
            cell_h - 3.0,
            "none",
            true,
        );
    }
}

/// The legend below the grid: the three bands on one line, n/a and undecided on the next.
fn legend(svg: &mut String, layout: &Layout, rung: Rung) {
    let ly = layout.top + layout.grid_h + 26.0;
    let entries: [(&str, bool, &str); 5] = [
        (BAND_COLOURS[0], false, "|error| < 1 %"),
        (BAND_COLOURS[1], false, "1 % ≤ |error| < 5 %"),
        (BAND_COLOURS[2], false, "|error| ≥ 5 %"),
        (
            UNDEFINED_COLOUR,
            false,
            match rung {
                Rung::Closed(_) => "n/a: no model value",
                Rung::Atlas => "n/a: beyond the atlas",
            },
        ),
        (
            "#ffffff",
            true,
            "undecided: within twice our error of the band edge",
        ),
    ];
    let mut x = 16.0;
    for (k, (fill, dashed, label)) in entries.iter().enumerate() {
        if k == 3 {
            x = 16.0;
        }
        let y = if k < 3 { ly } else { ly + 26.0 };
        rect(svg, x, y - 12.0, 16.0, 16.0, fill, *dashed);
        text(svg, x + 22.0, y + 1.0, 12, "start", label);
        x += 36.0 + 7.0 * label.chars().count() as f64;
    }
}
