//! Tests of the cameras, with a straightforward reference renderer the fast path must match
//! byte for byte.

use nalgebra::Vector3;

use granular::model::config::PartitionAxis;
use granular::model::walls::PartitionGeom;

use super::quantise::mono8;
use super::raster::{depth_key, GrainRaster};
use super::*;

const HALF: f64 = 0.015;
const R: f64 = 0.5e-3;

fn scene<'a>(pos: &'a [Vector3<f64>], radii: &'a [f64], parts: &'a [PartitionGeom]) -> Scene<'a> {
    Scene {
        positions: pos,
        radii,
        half_width_x_m: HALF,
        half_width_y_m: HALF,
        z_min_m: -0.03,
        z_max_m: 0.03,
        z_bottom_m: -0.02,
        z_top_m: 0.02,
        partitions: parts,
        box_dz_m: 0.0,
    }
}

fn nearest_pixel(proj: &Projection, p: &Vector3<f64>) -> (u32, u32) {
    let (u, v) = proj.pixel_from_cell(p);
    (u.round() as u32, v.round() as u32)
}

fn expected_grain_level(proj: &Projection, p: &Vector3<f64>, r: f64, col: u32, row: u32) -> u8 {
    let (u, v) = proj.pixel_from_cell(p);
    let dx = (col as f64 - u) / proj.fx_px_per_m;
    let dy = (row as f64 - v) / proj.fy_px_per_m;
    let q = 1.0 - (dx * dx + dy * dy) / (r * r);
    grain_level(q.max(0.0).sqrt()).round() as u8
}

#[test]
fn frame_size_and_mono8_length() -> Result<(), CameraError> {
    let cfg = CameraConfig::default();
    let f = render(&cfg, CameraView::A, &scene(&[], &[], &[]))?;
    assert_eq!((f.width, f.height), (256, 512));
    assert_eq!(f.data.len(), 256 * 512);
    let cfg = CameraConfig { width_px: 100, height_px: 37, ..cfg };
    let f = render(&cfg, CameraView::B, &scene(&[], &[], &[]))?;
    assert_eq!(f.data.len(), 100 * 37);
    Ok(())
}

#[test]
fn a_grain_is_where_it_is() -> Result<(), CameraError> {
    let cfg = CameraConfig::default();
    // Camera a: y = +5 mm lies left of centre (image right = −y); z = +4 mm above centre.
    let p = Vector3::new(1e-3, 5e-3, 4e-3);
    let f = render(&cfg, CameraView::A, &scene(&[p], &[R], &[]))?;
    let proj = Projection::new(&cfg, CameraView::A, HALF, HALF, -0.03, 0.03)?;
    let (col, row) = nearest_pixel(&proj, &p);
    // Scale 256 px / 30 mm: y = +5 mm → u = 127.5 − 42.67 ≈ 84.8; z = +4 mm → v = 255.5 − 34.1.
    assert_eq!((col, row), (85, 221));
    let centre = f.pixel(col, row).ok_or(CameraError::NoSnapshot)?;
    assert_eq!(centre, expected_grain_level(&proj, &p, R, col, row));
    assert!(centre > 190, "centre {centre}");
    // Three radii away (12.8 px) along either axis: background.
    let off = (3.0 * R * proj.fx_px_per_m).round() as u32;
    for (c, r) in [(col + off, row), (col - off, row), (col, row + off), (col, row - off)] {
        assert_eq!(f.pixel(c, r), Some(BACKGROUND_LEVEL as u8), "pixel ({c}, {r})");
    }
    // Camera b sees x: x = +1 mm → right of centre.
    let fb = render(&cfg, CameraView::B, &scene(&[p], &[R], &[]))?;
    let pb = Projection::new(&cfg, CameraView::B, HALF, HALF, -0.03, 0.03)?;
    let (cb, rb) = nearest_pixel(&pb, &p);
    assert_eq!((cb, rb), (136, 221));
    assert!(fb.pixel(cb, rb).unwrap_or(0) > 190);
    Ok(())
}

#[test]
fn nearer_grain_occludes_farther_whatever_the_order() -> Result<(), CameraError> {
    let cfg = CameraConfig::default();
    let proj = Projection::new(&cfg, CameraView::A, HALF, HALF, -0.03, 0.03)?;
    // Near (x = −5 mm, small) and far (x = +5 mm, larger, centred 0.6 mm higher) grain.
    let near = Vector3::new(-5e-3, 0.0, 0.0);
    let far = Vector3::new(5e-3, 0.0, 0.6e-3);
    let (col, row) = nearest_pixel(&proj, &near);
    let want_near = expected_grain_level(&proj, &near, R, col, row);
    let want_far = expected_grain_level(&proj, &far, 1e-3, col, row);
    assert!(want_near > want_far + 10, "test needs distinct shading: {want_near} vs {want_far}");
    for (pos, radii) in [([near, far], [R, 1e-3]), ([far, near], [1e-3, R])] {
        let f = render(&cfg, CameraView::A, &scene(&pos, &radii, &[]))?;
        assert_eq!(f.pixel(col, row), Some(want_near));
    }
    // Seen by camera b (depth along y) the two are side by side: both visible.
    let fb = render(&cfg, CameraView::B, &scene(&[near, far], &[R, 1e-3], &[]))?;
    let pb = Projection::new(&cfg, CameraView::B, HALF, HALF, -0.03, 0.03)?;
    for p in [near, far] {
        let (c, r) = nearest_pixel(&pb, &p);
        assert!(fb.pixel(c, r).unwrap_or(0) > 150);
    }
    Ok(())
}

#[test]
fn sub_pixel_grain_still_shows() -> Result<(), CameraError> {
    let cfg = CameraConfig::default();
    // r = 20 µm is 0.17 px; centred between pixel centres it would cover none of them.
    let p = [Vector3::new(0.0, 0.0, 0.0)];
    let f = render(&cfg, CameraView::A, &scene(&p, &[20e-6], &[]))?;
    assert_eq!(f.pixel(128, 256), Some(GRAIN_PEAK_LEVEL as u8));
    assert_eq!(f.pixel(127, 255), Some(BACKGROUND_LEVEL as u8));
    Ok(())
}

#[test]
fn pistons_on_the_right_rows() -> Result<(), CameraError> {
    let cfg = CameraConfig::default();
    let mut s = scene(&[], &[], &[]);
    s.z_bottom_m = -0.012;
    s.z_top_m = 0.017;
    let f = render(&cfg, CameraView::A, &s)?;
    let proj = Projection::for_scene(&cfg, CameraView::A, &s)?;
    // Face rows: v = 255.5 − z·512/0.06. Bottom −12 mm → 357.9; top +17 mm → 110.4.
    let v_bottom = proj.cy_px - s.z_bottom_m * proj.fy_px_per_m;
    let v_top = proj.cy_px - s.z_top_m * proj.fy_px_per_m;
    assert!((v_bottom - 357.9).abs() < 0.05 && (v_top - 110.4).abs() < 0.05);
    let piston = PISTON_LEVEL as u8;
    let bg = BACKGROUND_LEVEL as u8;
    let col = 100;
    assert_eq!(f.pixel(col, v_bottom.ceil() as u32), Some(piston));
    assert_eq!(f.pixel(col, 511), Some(piston));
    assert_eq!(f.pixel(col, v_bottom.floor() as u32), Some(bg));
    assert_eq!(f.pixel(col, v_top.floor() as u32), Some(piston));
    assert_eq!(f.pixel(col, 0), Some(piston));
    assert_eq!(f.pixel(col, v_top.ceil() as u32), Some(bg));
    // Every pixel of a piston row is piston, walls included.
    assert_eq!(f.pixel(0, 400), Some(piston));
    // Side walls on the first and last columns between the pistons.
    assert_eq!(f.pixel(0, 250), Some(WALL_LEVEL as u8));
    assert_eq!(f.pixel(255, 250), Some(WALL_LEVEL as u8));
    Ok(())
}

#[test]
fn partitions_edge_on_and_face_on() -> Result<(), CameraError> {
    let cfg = CameraConfig::default();
    let parts = [
        PartitionGeom { axis: PartitionAxis::Y, half_span_m: HALF, z_lo_m: -0.015, z_hi_m: 0.015 },
        PartitionGeom { axis: PartitionAxis::X, half_span_m: HALF, z_lo_m: -0.005, z_hi_m: 0.005 },
    ];
    let s = scene(&[], &[], &parts);
    let f = render(&cfg, CameraView::A, &s)?;
    let wall = Some(WALL_LEVEL as u8);
    let bg = Some(BACKGROUND_LEVEL as u8);
    // The y-normal plate is edge-on for camera a: column round(127.5) = 128, |z| ≤ 15 mm.
    assert_eq!(f.pixel(128, 256), wall);
    assert_eq!(f.pixel(128, 140), wall);
    assert_eq!(f.pixel(128, 100), bg);
    // The x-normal plate is face-on: its top and bottom edges as rows.
    let proj = Projection::for_scene(&cfg, CameraView::A, &s)?;
    let row_hi = (proj.cy_px - 0.005 * proj.fy_px_per_m).round() as u32;
    assert_eq!(f.pixel(40, row_hi), wall);
    assert_eq!(f.pixel(40, row_hi - 3), bg);
    // Camera b: the roles swap.
    let fb = render(&cfg, CameraView::B, &s)?;
    assert_eq!(fb.pixel(128, 100), bg);
    assert_eq!(fb.pixel(128, 256), wall);
    assert_eq!(fb.pixel(40, row_hi), bg);
    Ok(())
}

#[test]
fn exposure_scales_brightness_and_saturates() -> Result<(), CameraError> {
    let p = [Vector3::new(0.0, 0.0, 0.0)];
    let cfg = CameraConfig { exposure_s: 2.0 * REFERENCE_EXPOSURE_S, ..CameraConfig::default() };
    let f = render(&cfg, CameraView::A, &scene(&p, &[R], &[]))?;
    assert_eq!(f.pixel(10, 256), Some(2 * BACKGROUND_LEVEL as u8));
    assert_eq!(f.pixel(128, 256), Some(255));
    assert_eq!(f.pixel(0, 511), Some(255));
    let dim = CameraConfig { exposure_s: 0.5 * REFERENCE_EXPOSURE_S, ..CameraConfig::default() };
    let f = render(&dim, CameraView::A, &scene(&p, &[R], &[]))?;
    assert_eq!(f.pixel(10, 256), Some(6));
    Ok(())
}

#[test]
fn motion_blur_averages_snapshots() -> Result<(), CameraError> {
    let cfg = CameraConfig::default();
    let a = [Vector3::new(0.0, 5e-3, 0.0)];
    let b = [Vector3::new(0.0, -5e-3, 0.0)];
    let mut r = Renderer::new(cfg)?;
    let f = r.render_blurred(CameraView::A, &[scene(&a, &[R], &[]), scene(&b, &[R], &[])])?;
    let proj = Projection::new(&cfg, CameraView::A, HALF, HALF, -0.03, 0.03)?;
    for p in [a[0], b[0]] {
        let (c, row) = nearest_pixel(&proj, &p);
        let want = (0.5 * (expected_grain_level(&proj, &p, R, c, row) as f64 + BACKGROUND_LEVEL)).round();
        let got = f.pixel(c, row).unwrap_or(0) as f64;
        assert!((got - want).abs() <= 1.0, "{got} vs {want}");
    }
    assert_eq!(r.render_blurred(CameraView::A, &[]), Err(CameraError::NoSnapshot));
    Ok(())
}

#[test]
fn intrinsics_are_orthographic_and_match_the_projection() -> Result<(), CameraError> {
    let cfg = CameraConfig::default();
    let s = scene(&[], &[], &[]);
    for view in CameraView::ALL {
        let proj = Projection::for_scene(&cfg, view, &s)?;
        let k = intrinsics(&cfg, view, &s)?;
        assert!((k.fx_px_per_m - 256.0 / 0.03).abs() < 1e-9);
        assert!((k.fy_px_per_m - 512.0 / 0.06).abs() < 1e-9);
        assert_eq!((k.cx_px, k.cy_px), (127.5, 255.5));
        assert_eq!(k.distortion_model, "plumb_bob");
        assert_eq!(k.d, [0.0; 5]);
        assert_eq!(&k.p[8..], &[0.0, 0.0, 0.0, 1.0]);
        // P applied to the optical-frame point gives the pixel, whatever the depth.
        let (rot, origin) = proj.cell_from_optical();
        assert!((rot.determinant() - 1.0).abs() < 1e-12);
        let p_cell = Vector3::new(3e-3, -7e-3, 11e-3);
        let o = rot.transpose() * (p_cell - origin);
        let u = k.p[0] * o.x + k.p[1] * o.y + k.p[2] * o.z + k.p[3];
        let v = k.p[4] * o.x + k.p[5] * o.y + k.p[6] * o.z + k.p[7];
        let (pu, pv) = proj.pixel_from_cell(&p_cell);
        assert!((u - pu).abs() < 1e-9 && (v - pv).abs() < 1e-9);
        assert!((o.z - proj.depth_m(&p_cell)).abs() < 1e-12);
    }
    Ok(())
}

#[test]
fn bad_inputs_are_errors() {
    let bad = CameraConfig { exposure_s: 0.02, ..CameraConfig::default() };
    assert!(matches!(Renderer::new(bad), Err(CameraError::Config(_))));
    let zero = CameraConfig { width_px: 0, ..CameraConfig::default() };
    assert!(matches!(Renderer::new(zero), Err(CameraError::Config(_))));
    let cfg = CameraConfig::default();
    let p = [Vector3::new(0.0, 0.0, 0.0)];
    let s = scene(&p, &[], &[]);
    assert_eq!(render(&cfg, CameraView::A, &s), Err(CameraError::LengthMismatch { positions: 1, radii: 0 }));
    let nan = [Vector3::new(f64::NAN, 0.0, 0.0)];
    assert_eq!(
        render(&cfg, CameraView::A, &scene(&nan, &[R], &[])),
        Err(CameraError::InvalidGrain { index: 0 })
    );
    let mut s = scene(&[], &[], &[]);
    s.z_max_m = s.z_min_m;
    assert!(matches!(render(&cfg, CameraView::B, &s), Err(CameraError::Config(_))));
}

#[test]
fn config_toml_defaults_and_unknown_fields() -> Result<(), toml::de::Error> {
    let c: CameraConfig = toml::from_str("frame_rate_hz = 500.0")?;
    assert_eq!(c, CameraConfig { frame_rate_hz: 500.0, ..CameraConfig::default() });
    assert!(toml::from_str::<CameraConfig>("fps = 5.0").is_err());
    let back: CameraConfig = toml::from_str(&toml::to_string(&c).unwrap_or_default())?;
    assert_eq!(back, c);
    Ok(())
}

/// Many grains in a dense frame render in a few milliseconds (timing printed; the bound is
/// loose so a loaded CI machine does not fail it).
#[test]
fn four_thousand_grains_are_fast() -> Result<(), CameraError> {
    let mut pos = Vec::new();
    let mut k = 0u64;
    while pos.len() < 4000 {
        // Deterministic quasi-random fill of the slab |z| < 18 mm.
        k += 1;
        let h = |s: u64| ((k.wrapping_mul(s) % 10_007) as f64 / 10_007.0) - 0.5;
        pos.push(Vector3::new(0.028 * h(7919), 0.028 * h(104_729), 0.036 * h(1_299_709)));
    }
    let radii = vec![R; pos.len()];
    let s = scene(&pos, &radii, &[]);
    let mut r = Renderer::new(CameraConfig::default())?;
    let _ = r.render(CameraView::A, &s)?;
    let t0 = std::time::Instant::now();
    let n = 20;
    for _ in 0..n {
        for view in CameraView::ALL {
            let f = r.render(view, &s)?;
            assert_eq!(f.data.len(), 256 * 512);
        }
    }
    let per_frame_ms = t0.elapsed().as_secs_f64() * 1e3 / (2 * n) as f64;
    eprintln!("4000-grain frame: {per_frame_ms:.3} ms");
    assert!(per_frame_ms < 50.0, "{per_frame_ms} ms per frame");
    Ok(())
}

/// The straightforward renderer: every grain in index order over its whole bounding box,
/// each pixel by [`GrainRaster`]'s rule (f64 disc membership, f32 shading), depth-tested
/// (an exact tie to the nearer key, then the lower index), then `round().clamp()` to mono8.
fn reference_frame(r: &mut Renderer, view: CameraView, s: &Scene<'_>) -> Result<Vec<u8>, CameraError> {
    let proj = Projection::for_scene(&r.config, view, s)?;
    let (w, h) = (proj.width_px as usize, proj.height_px as usize);
    r.intensity = vec![BACKGROUND_LEVEL as f32; w * h];
    r.depth = vec![f32::INFINITY; w * h];
    let mut owner: Vec<Option<(u64, usize)>> = vec![None; w * h];
    r.draw_walls(&proj, s);
    for (index, (p, &rad)) in s.positions.iter().zip(s.radii).enumerate() {
        let key = (depth_key(proj.depth_m(p) - rad), index);
        let g = GrainRaster::new(&proj, p, rad);
        let Some((c0, c1, r0, r1)) = g.bounds(w as i64, h as i64) else {
            continue;
        };
        for row in r0..=r1 {
            for col in c0..=c1 {
                let shaded = if c0 == c1 && r0 == r1 { Some(g.single(col, row)) } else { g.pixel(col, row) };
                let k = row as usize * w + col as usize;
                if let Some((depth, level)) = shaded {
                    let tie_won = owner[k].is_some_and(|o| key < o);
                    if depth < r.depth[k] || (depth == r.depth[k] && tie_won) {
                        r.depth[k] = depth;
                        r.intensity[k] = level;
                        owner[k] = Some(key);
                    }
                }
            }
        }
    }
    r.draw_pistons(&proj, s);
    let gain = r.config.exposure_gain() as f32;
    Ok(r.intensity.iter().map(|&i| (i * gain).round().clamp(0.0, 255.0) as u8).collect())
}

/// 3000 overlapping grains of mixed radii (0.05 R to 1.55 R, sub-pixel ones included),
/// a deterministic quasi-random fill of the slab |z| < 18 mm.
fn mixed_grains() -> (Vec<Vector3<f64>>, Vec<f64>) {
    let mut pos = Vec::new();
    let mut radii = Vec::new();
    let mut k = 0u64;
    while pos.len() < 3000 {
        k += 1;
        let h = |s: u64| ((k.wrapping_mul(s) % 10_007) as f64 / 10_007.0) - 0.5;
        pos.push(Vector3::new(0.028 * h(7919), 0.028 * h(104_729), 0.036 * h(1_299_709)));
        radii.push(R * (0.05 + 1.5 * (h(15_485_863) + 0.5)));
    }
    (pos, radii)
}

/// The AVX2 and the baseline (SSE2) builds of the grain loop give the same bytes (where the
/// CPU has AVX2; elsewhere both renders take the baseline path).
#[test]
fn avx2_and_baseline_paths_agree() -> Result<(), CameraError> {
    let (pos, radii) = mixed_grains();
    let s = scene(&pos, &radii, &[]);
    let mut simd = Renderer::new(CameraConfig::default())?;
    let mut baseline = Renderer::new(CameraConfig::default())?;
    baseline.avx2 = false;
    for view in CameraView::ALL {
        assert_eq!(simd.render(view, &s)?, baseline.render(view, &s)?, "{view:?}");
    }
    Ok(())
}

/// An exact depth tie at a pixel goes to the grain with the nearer nearest point (the order
/// of the old nearest-first stable sort), not to the grain drawn first: grain 1 (nearer
/// key) seen off-centre ties with grain 0 seen at its centre, and grain 1 shows.
#[test]
fn exact_depth_tie_goes_to_the_nearer_key() -> Result<(), CameraError> {
    let cfg = CameraConfig::default();
    let proj = Projection::for_scene(&cfg, CameraView::A, &scene(&[], &[], &[]))?;
    let cell = |col: f64, row: f64, x: f64| {
        Vector3::new(
            x,
            -(col - proj.cx_px) / proj.fx_px_per_m,
            proj.z_mid_m - (row - proj.cy_px) / proj.fy_px_per_m,
        )
    };
    let (col, row) = (103i64, 200i64);
    // Grain 1: centred 3 px left of the pixel, so cos θ ≈ 0.7 there.
    let a = cell(100.0, 200.0, -5e-3);
    let ga = GrainRaster::new(&proj, &a, R);
    let (depth_a, level_a) = ga.pixel(col, row).ok_or(CameraError::NoSnapshot)?;
    // Grain 0: centred on the pixel, moved along the view until its depth there is the same f32.
    let r_b = 0.3e-3;
    let x0 = f64::from(depth_a) - proj.half_depth_m + r_b;
    let b = (-3000..3000)
        .map(|k| cell(col as f64, row as f64, x0 + k as f64 * 1e-11))
        .find(|b| GrainRaster::new(&proj, b, r_b).pixel(col, row).is_some_and(|(d, _)| d == depth_a))
        .ok_or(CameraError::NoSnapshot)?;
    let (_, level_b) = GrainRaster::new(&proj, &b, r_b).pixel(col, row).ok_or(CameraError::NoSnapshot)?;
    assert!(depth_key(proj.depth_m(&a) - R) < depth_key(proj.depth_m(&b) - r_b));
    assert!(level_b > level_a + 20.0, "{level_b} vs {level_a}");
    let (pos, radii) = ([b, a], [r_b, R]);
    let s = scene(&pos, &radii, &[]);
    let mut baseline = Renderer::new(cfg)?;
    baseline.avx2 = false;
    for mut renderer in [Renderer::new(cfg)?, baseline] {
        let f = renderer.render(CameraView::A, &s)?;
        assert_eq!(f.pixel(col as u32, row as u32), Some(mono8(level_a)));
        assert_eq!(f.data, reference_frame(&mut Renderer::new(cfg)?, CameraView::A, &s)?);
    }
    Ok(())
}

/// Pixel centres on the limb (grains centred on a pixel centre, radii of whole pixels) are
/// where the f32 `q` cannot decide: the fast path's exact f64 test there gives the
/// reference's image.
#[test]
fn limb_pixels_follow_the_exact_test() -> Result<(), CameraError> {
    let cfg = CameraConfig::default();
    let proj = Projection::for_scene(&cfg, CameraView::A, &scene(&[], &[], &[]))?;
    let mut pos = Vec::new();
    let mut radii = Vec::new();
    for (i, radius_px) in [2.0, 3.0, 4.0, 5.0, 7.0, 10.0].into_iter().enumerate() {
        let (col, row) = (20.0 + 40.0 * i as f64, 100.0 + 40.0 * i as f64);
        let y = -(col - proj.cx_px) / proj.fx_px_per_m;
        let z = proj.z_mid_m - (row - proj.cy_px) / proj.fy_px_per_m;
        pos.push(Vector3::new(-5e-3 + 1e-3 * i as f64, y, z));
        radii.push(radius_px / proj.fx_px_per_m);
    }
    // The scene must hold pixels within eps of the limb, else this tests nothing.
    let mut near_limb = 0;
    for (p, &rad) in pos.iter().zip(&radii) {
        let g = GrainRaster::new(&proj, p, rad);
        let (c0, c1, r0, r1) = g.bounds(256, 512).ok_or(CameraError::NoSnapshot)?;
        for row in r0..=r1 {
            for col in c0..=c1 {
                near_limb += usize::from(g.q((col - g.col_mid) as f32, g.base_q(row)).abs() <= g.eps);
            }
        }
    }
    assert!(near_limb >= 24, "{near_limb} pixels near the limb");
    let s = scene(&pos, &radii, &[]);
    let (mut fast, mut slow) = (Renderer::new(cfg)?, Renderer::new(cfg)?);
    for view in CameraView::ALL {
        let f = fast.render(view, &s)?;
        assert_eq!(f.data, reference_frame(&mut slow, view, &s)?, "{view:?}");
    }
    Ok(())
}

/// The fast path (chunks of LANES pixels, the exact test near the limb, ties by key,
/// integer rounding) gives the
/// reference renderer's image: 3000 overlapping grains of mixed radii, both views, a
/// bright exposure that saturates, sub-pixel grains included.
#[test]
fn fast_renderer_matches_the_reference() -> Result<(), CameraError> {
    let (pos, radii) = mixed_grains();
    let s = scene(&pos, &radii, &[]);
    for gain_cfg in [
        CameraConfig::default(),
        CameraConfig { exposure_s: 2.0 * REFERENCE_EXPOSURE_S, ..CameraConfig::default() },
    ] {
        let mut fast = Renderer::new(gain_cfg)?;
        let mut slow = Renderer::new(gain_cfg)?;
        for view in CameraView::ALL {
            let f = fast.render(view, &s)?;
            let reference = reference_frame(&mut slow, view, &s)?;
            let differ = f.data.iter().zip(&reference).filter(|(a, b)| a != b).count();
            assert_eq!(differ, 0, "{view:?}: {differ} pixels differ");
        }
    }
    Ok(())
}
