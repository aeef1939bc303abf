//! What the demo's headless tests share: the app and the scene.

use bevy::mesh::Mesh3d;
use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd_examples::demo::{DemoLattice, DemoModel, DemoPlugin, obj};

/// The demo's logic on the headless test app.
pub fn app() -> App {
    let mut app = bevy_ffd::testing::headless_app_with(DemoPlugin);
    // Keys without InputPlugin, whose frame start would clear presses made between
    // updates before the demo sees them.
    app.init_resource::<ButtonInput<KeyCode>>();
    app
}

/// The demo scene without rendering: the lattice and the ball from assets/ball.obj.
pub fn scene(app: &mut App) -> (Entity, Entity) {
    let (ball, _) = obj::load(std::path::Path::new("assets/ball.obj")).unwrap();
    let handle = app.world_mut().resource_mut::<Assets<Mesh>>().add(ball);
    let lattice = app
        .world_mut()
        .spawn((FfdLattice::new(UVec3::splat(3)), DemoLattice))
        .id();
    let model = app
        .world_mut()
        .spawn((Mesh3d(handle), FfdTarget(lattice), DemoModel))
        .id();
    for _ in 0..3 {
        app.update();
    }
    (lattice, model)
}
