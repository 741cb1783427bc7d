//! Renderer sanity on small hand-made grids: geometry (a wall ahead, turning, pitch, camera
//! height), appearance (per-building palettes, per-region colours) and determinism.

use std::sync::Arc;
use vmsr_runtime::hal::Camera;
use vmsr_runtime::pose::Pose;
use vmsr_sim::camera::SimCamera;
use vmsr_sim::render::{CameraModel, Renderer};
use vmsr_sim::robot::write_pose;
use vmsr_sim::{OccupancyGrid, Region, RegionKind};

fn region(id: u16, kind: RegionKind) -> Region {
    Region {
        id,
        kind,
        name: format!("r{id}"),
    }
}

/// A 10 m (east-west) by 4 m room, walls one cell thick, origin at (0, 0). The western half
/// is region 0, the eastern half region 1, so turning shows different colours.
fn room() -> OccupancyGrid {
    let (w, h) = (202, 82);
    let regions = vec![region(0, RegionKind::Room), region(1, RegionKind::Room)];
    let mut g = OccupancyGrid::new(w, h, 0.05, (0.0, 0.0), regions);
    for j in 1..h - 1 {
        for i in 1..w - 1 {
            g.set_free(i, j, true);
            g.set_region(i, j, u16::from(i >= w / 2));
        }
    }
    g
}

fn camera(pitch_deg: f32, height_m: f32) -> CameraModel {
    CameraModel {
        height_m,
        pitch_deg,
        hfov_deg: 60.0,
        width: 80,
        height: 60,
    }
}

fn frame(r: &Renderer, pose: Pose) -> image::RgbImage {
    let mut img = image::RgbImage::new(1, 1);
    r.render(&pose, &mut img);
    img
}

fn differing_pixels(a: &image::RgbImage, b: &image::RgbImage) -> f32 {
    let n = a.pixels().zip(b.pixels()).filter(|(p, q)| p != q).count();
    n as f32 / (a.width() * a.height()) as f32
}

#[test]
fn wall_straight_ahead_fills_the_middle_columns() {
    let r = Renderer::from_grid(&room(), 1, camera(-15.0, 1.2)).unwrap();
    // 0.5 m from the east wall, facing it: the middle columns are wall top to bottom.
    let near = r.wall_rows(&Pose::new(9.55, 2.05, 0.0));
    for rows in &near[30..50] {
        assert_eq!(rows.clone(), 0..60, "{near:?}");
    }
    // 9.5 m from the west wall, facing it level: the same columns show a short band of wall
    // with ceiling above and floor below.
    let level = Renderer::from_grid(&room(), 1, camera(0.0, 1.2)).unwrap();
    let far = level.wall_rows(&Pose::new(9.55, 2.05, std::f32::consts::PI));
    for rows in &far[30..50] {
        assert!(rows.start > 0 && rows.end < 60, "{rows:?}");
        assert!(rows.len() < 30, "{rows:?}");
    }
    // The band is centred where plain geometry puts it: bottom edge at horizon + f * h / d.
    let cam = camera(0.0, 1.2);
    let d = 9.55 - 0.05;
    let bottom = cam.horizon_row() + cam.focal_px() * 1.2 / d;
    assert!(
        (far[40].end as f32 - bottom).abs() <= 1.0,
        "{:?} vs {bottom}",
        far[40]
    );
}

#[test]
fn turning_changes_the_view() {
    let r = Renderer::from_grid(&room(), 2, camera(-15.0, 1.2)).unwrap();
    let a = frame(&r, Pose::new(5.0, 2.0, 0.0));
    let b = frame(&r, Pose::new(5.0, 2.0, 30f32.to_radians()));
    let c = frame(&r, Pose::new(5.0, 2.0, std::f32::consts::PI));
    assert!(
        differing_pixels(&a, &b) > 0.3,
        "{}",
        differing_pixels(&a, &b)
    );
    assert!(
        differing_pixels(&a, &c) > 0.5,
        "{}",
        differing_pixels(&a, &c)
    );
}

#[test]
fn pitch_moves_the_horizon() {
    let level = camera(0.0, 1.2);
    let down = camera(-25.0, 1.2);
    let up = camera(5.0, 1.2);
    assert!((level.horizon_row() - 30.0).abs() < 1e-4);
    assert!(down.horizon_row() < level.horizon_row());
    assert!(up.horizon_row() > level.horizon_row());
    // Looking down lifts the far wall's foot in the image and shows more floor.
    let pose = Pose::new(1.0, 2.05, 0.0);
    let grid = room();
    let level_rows = Renderer::from_grid(&grid, 3, level)
        .unwrap()
        .wall_rows(&pose);
    let down_rows = Renderer::from_grid(&grid, 3, down)
        .unwrap()
        .wall_rows(&pose);
    assert!(
        down_rows[40].end + 10 < level_rows[40].end,
        "{down_rows:?} {level_rows:?}"
    );
    assert!(down_rows[40].start < level_rows[40].start);
}

#[test]
fn a_higher_camera_sees_the_wall_foot_lower() {
    let pose = Pose::new(1.0, 2.05, 0.0);
    let grid = room();
    let low = Renderer::from_grid(&grid, 4, camera(-15.0, 0.8))
        .unwrap()
        .wall_rows(&pose);
    let high = Renderer::from_grid(&grid, 4, camera(-15.0, 1.6))
        .unwrap()
        .wall_rows(&pose);
    assert!(high[40].end > low[40].end, "{:?} {:?}", high[40], low[40]);
    // And the floor texture itself changes with height.
    let a = frame(
        &Renderer::from_grid(&grid, 4, camera(-15.0, 0.8)).unwrap(),
        pose,
    );
    let b = frame(
        &Renderer::from_grid(&grid, 4, camera(-15.0, 1.6)).unwrap(),
        pose,
    );
    assert!(differing_pixels(&a, &b) > 0.2);
}

#[test]
fn same_inputs_same_bytes_and_palettes_differ_between_buildings() {
    let grid = room();
    let pose = Pose::new(3.3, 1.7, 0.4);
    let a = frame(
        &Renderer::from_grid(&grid, 7, camera(-10.0, 1.1)).unwrap(),
        pose,
    );
    let b = frame(
        &Renderer::from_grid(&grid, 7, camera(-10.0, 1.1)).unwrap(),
        pose,
    );
    assert_eq!(a.as_raw(), b.as_raw());
    let other = frame(
        &Renderer::from_grid(&grid, 8, camera(-10.0, 1.1)).unwrap(),
        pose,
    );
    assert!(differing_pixels(&a, &other) > 0.5);
}

#[test]
fn regions_get_their_own_floor_colours() {
    let grid = room();
    let r = Renderer::from_grid(&grid, 5, camera(-60.0, 1.2)).unwrap();
    // Looking steeply down at the floor of each half from the same distance.
    let west = frame(&r, Pose::new(2.5, 2.0, 0.0));
    let east = frame(&r, Pose::new(7.5, 2.0, 0.0));
    assert!(differing_pixels(&west, &east) > 0.5);
}

#[test]
fn door_frames_have_their_own_colour() {
    // Two rooms separated by a wall at x = 5 m with a 1 m doorway; the jambs are door frame.
    let regions = vec![
        region(0, RegionKind::Room),
        region(1, RegionKind::Room),
        region(2, RegionKind::Door),
    ];
    let (w, h) = (202, 82);
    let mut g = OccupancyGrid::new(w, h, 0.05, (0.0, 0.0), regions);
    for j in 1..h - 1 {
        for i in 1..w - 1 {
            let wall = (99..103).contains(&i);
            let door = wall && (31..51).contains(&j);
            g.set_free(i, j, !wall || door);
            g.set_region(i, j, if door { 2 } else { u16::from(i >= 100) });
        }
    }
    let r = Renderer::from_grid(&g, 9, camera(0.0, 1.2)).unwrap();
    // Facing the dividing wall from 2 m, away from the door: a plain wall; facing a jamb: the
    // frame colour, which differs.
    let plain = frame(&r, Pose::new(3.0, 0.8, 0.0));
    let jamb = frame(&r, Pose::new(3.0, 1.5, 0.0));
    assert_ne!(plain.get_pixel(40, 30), jamb.get_pixel(40, 30));
    // The doorway itself shows the far room through it.
    let through = r.wall_rows(&Pose::new(3.0, 2.0, 0.0));
    let plain_rows = r.wall_rows(&Pose::new(3.0, 0.8, 0.0));
    assert!(through[40].len() < plain_rows[40].len());
}

#[test]
fn any_resolution_and_bad_cameras_are_refused_by_name() {
    let grid = room();
    for (w, h) in [(1, 1), (8, 6), (128, 128), (333, 17)] {
        let cam = CameraModel {
            width: w,
            height: h,
            ..camera(-15.0, 1.2)
        };
        let img = frame(
            &Renderer::from_grid(&grid, 1, cam).unwrap(),
            Pose::new(5.0, 2.0, 1.0),
        );
        assert_eq!(img.dimensions(), (w, h));
    }
    let bad = CameraModel {
        hfov_deg: 0.0,
        ..camera(-15.0, 1.2)
    };
    let e = Renderer::from_grid(&grid, 1, bad).unwrap_err().to_string();
    assert!(e.contains("hfov_deg"), "{e}");
    let bad = CameraModel {
        width: 0,
        ..camera(-15.0, 1.2)
    };
    let e = Renderer::from_grid(&grid, 1, bad).unwrap_err().to_string();
    assert!(e.contains("width"), "{e}");
}

#[test]
fn sim_camera_renders_the_pose_behind_its_handle() {
    let grid = room();
    let r = Renderer::from_grid(&grid, 6, camera(-15.0, 1.2)).unwrap();
    let expected = frame(&r, Pose::new(6.0, 1.0, 2.0));
    let handle = Arc::new(std::sync::Mutex::new(Pose::new(1.0, 1.0, 0.0)));
    let mut cam = SimCamera::new(r, Arc::clone(&handle));
    write_pose(&handle, Pose::new(6.0, 1.0, 2.0));
    let mut img = image::RgbImage::new(3, 3);
    cam.capture(&mut img).unwrap();
    assert_eq!(img.dimensions(), (80, 60));
    assert_eq!(img.as_raw(), expected.as_raw());
}
