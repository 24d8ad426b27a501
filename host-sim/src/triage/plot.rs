//! Small SVG plots of TreeSHAP attributions: a force (waterfall) plot of one prediction and a
//! summary bar plot of mean |attribution| per feature. Colours as shap's: red pushes the output
//! up, blue pushes it down.

use std::fmt::Write;

const RED: &str = "#ff0051";
const BLUE: &str = "#008bfb";

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// A force plot of one prediction, as a waterfall: from `base` (bottom) each of the `rows`
/// strongest features adds its attribution, the rest are lumped together, ending at
/// `base + sum(phi)`. `labels[i]` names feature `i` with its value.
pub fn force(title: &str, labels: &[String], phi: &[f32], base: f32, rows: usize) -> String {
    let mut order: Vec<usize> = (0..phi.len()).collect();
    order.sort_by(|&a, &b| phi[b].abs().total_cmp(&phi[a].abs()).then(a.cmp(&b)));
    let shown: Vec<usize> = order.iter().copied().take(rows).collect();
    let rest: f32 = order.iter().skip(rows).map(|&i| phi[i]).sum();
    let mut steps: Vec<(String, f32)> = shown.iter().map(|&i| (labels[i].clone(), phi[i])).collect();
    if order.len() > rows {
        steps.push((format!("{} other features", order.len() - rows), rest));
    }
    // Waterfall from the last (weakest) step up to the strongest, so the strongest is on top.
    steps.reverse();
    let mut lo = base;
    let mut hi = base;
    let mut cum = base;
    for (_, v) in &steps {
        cum += v;
        lo = lo.min(cum);
        hi = hi.max(cum);
    }
    let (w, left, right, row_h) = (760.0f32, 300.0f32, 40.0f32, 26.0f32);
    let span = (hi - lo).max(1e-6);
    let sx = |v: f32| left + (v - lo) / span * (w - left - right);
    let h = 70.0 + row_h * steps.len() as f32;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<text x="10" y="20" font-size="14">{}</text>"#, esc(title));
    let mut cum = base;
    let n = steps.len();
    for (k, (label, v)) in steps.iter().enumerate() {
        let y = 40.0 + row_h * (n - 1 - k) as f32;
        let (a, b) = (sx(cum), sx(cum + v));
        let (x0, x1) = (a.min(b), a.max(b).max(a.min(b) + 1.0));
        let colour = if *v >= 0.0 { RED } else { BLUE };
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="end">{}</text>"#,
            left - 8.0,
            y + 15.0,
            esc(label)
        );
        let _ = writeln!(
            s,
            r##"<rect x="{x0:.1}" y="{y}" width="{:.1}" height="{}" fill="{colour}"/><text x="{:.1}" y="{}" fill="#333">{:+.3}</text>"##,
            x1 - x0,
            row_h - 6.0,
            x1 + 4.0,
            y + 15.0,
            v
        );
        cum += v;
    }
    let y = 40.0 + row_h * n as f32;
    let _ = writeln!(
        s,
        r##"<line x1="{:.1}" y1="34" x2="{:.1}" y2="{y}" stroke="#999" stroke-dasharray="3,3"/><text x="{:.1}" y="{}" fill="#555">base {base:.3}</text>"##,
        sx(base),
        sx(base),
        sx(base),
        y + 14.0
    );
    let _ = writeln!(
        s,
        r##"<line x1="{:.1}" y1="34" x2="{:.1}" y2="{y}" stroke="#000"/><text x="{:.1}" y="{}">output {cum:.3} (margin)</text>"##,
        sx(cum),
        sx(cum),
        sx(cum),
        y + 28.0
    );
    s.push_str("</svg>\n");
    s
}

/// A summary bar plot: `values[i]` (mean |attribution|) of feature `names[i]`, largest on top.
pub fn summary(title: &str, names: &[&str], values: &[f32]) -> String {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[b].total_cmp(&values[a]).then(a.cmp(&b)));
    let max = values.iter().copied().fold(0.0f32, f32::max).max(1e-9);
    let (w, left, row_h) = (640.0f32, 160.0f32, 22.0f32);
    let h = 50.0 + row_h * order.len() as f32 + 20.0;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<text x="10" y="20" font-size="14">{}</text>"#, esc(title));
    for (k, &i) in order.iter().enumerate() {
        let y = 36.0 + row_h * k as f32;
        let bw = values[i] / max * (w - left - 80.0);
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="end">{}</text><rect x="{left}" y="{y}" width="{bw:.1}" height="{}" fill="{RED}"/><text x="{:.1}" y="{}">{:.3}</text>"#,
            left - 8.0,
            y + 14.0,
            esc(names[i]),
            row_h - 6.0,
            left + bw + 4.0,
            y + 14.0,
            values[i]
        );
    }
    let _ = writeln!(
        s,
        r##"<text x="{left}" y="{}" fill="#555">mean |TreeSHAP| of the predicted class (margin)</text>"##,
        h - 8.0
    );
    s.push_str("</svg>\n");
    s
}
