//! LIBERO's problem classes as data: arena, table, workspace offsets, cameras and target-zone
//! frames (`libero/envs/problems/*.py`), and the floor and wall styles of its arenas.

/// The arena kinds of `bddl_base_domain._load_model`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arena {
    Table,
    Kitchen,
    Study,
    LivingRoom,
    Floor,
}

impl Arena {
    /// The key of the robot's base placement table in an embodiment spec.
    pub fn key(self) -> &'static str {
        match self {
            Arena::Table => "table",
            Arena::Kitchen => "kitchen",
            Arena::Study => "study",
            Arena::LivingRoom => "living_room",
            Arena::Floor => "floor",
        }
    }
}

/// How a problem class turns `(:regions ...)` on its workspace into `TargetZone` sites.
#[derive(Debug, Clone, Copy)]
pub enum ZoneFrame {
    /// Centroid relative to the workspace origin, site 0.02 above the zone body's origin.
    Local,
    /// Centroid offset by the workspace, zone height at the workspace z, then shifted by `site_dz`.
    Workspace { site_dz: f64 },
}

/// A LIBERO problem class (`libero/envs/problems/*.py`): its arena and constants.
#[derive(Debug)]
pub struct ProblemClass {
    pub name: &'static str,
    /// Target name of regions on the arena's own surface (`kitchen_table`, `main_table`, ...).
    pub workspace: &'static str,
    /// Fixture category that is the arena itself, so LIBERO loads no object for it.
    pub arena_category: &'static str,
    pub arena: Arena,
    pub table_full_size: [f64; 3],
    pub workspace_offset: [f64; 3],
    /// `z_offset` of the fixture placement sampler.
    pub fixture_z_offset: f64,
    pub scene_xml: &'static str,
    pub floor_style: &'static str,
    pub wall_style: &'static str,
    /// Embodiment family: `mounted` or `on_the_ground`.
    pub family: &'static str,
    /// Body that receives the workspace's TargetZone sites.
    pub zone_body: &'static str,
    pub zone_frame: ZoneFrame,
    /// `(name, pos, quat wxyz)` set by `_setup_camera`.
    pub cameras: &'static [(&'static str, [f64; 3], [f64; 4])],
}

const KITCHEN_AGENTVIEW_QUAT: [f64; 4] =
    [0.6380177736282349, 0.3048497438430786, 0.30484986305236816, 0.6380177736282349];
const LIVING_AGENTVIEW_QUAT: [f64; 4] =
    [0.6182166934013367, 0.3432307541370392, 0.3432314395904541, 0.6182177066802979];
const GALLERY: (&str, [f64; 3], [f64; 4]) = (
    "galleryview",
    [2.844547668904445, 2.1279684793440667, 3.128616846013882],
    [0.42261379957199097, 0.23374411463737488, 0.41646939516067505, 0.7702690958976746],
);

pub static PROBLEM_CLASSES: &[ProblemClass] = &[
    ProblemClass {
        name: "libero_tabletop_manipulation",
        workspace: "main_table",
        arena_category: "table",
        arena: Arena::Table,
        table_full_size: [1.0, 1.2, 0.05],
        workspace_offset: [0.0, 0.0, 0.90],
        fixture_z_offset: 0.01 - 0.05,
        scene_xml: "scenes/libero_tabletop_base_style.xml",
        floor_style: "light-gray",
        wall_style: "light-gray-plaster",
        family: "mounted",
        zone_body: "table",
        zone_frame: ZoneFrame::Local,
        cameras: &[
            ("agentview", [0.6586131746834771, 0.0, 1.6103500240372423], KITCHEN_AGENTVIEW_QUAT),
            ("frontview", [1.0, 0.0, 1.48], [0.56, 0.43, 0.43, 0.56]),
            GALLERY,
        ],
    },
    ProblemClass {
        name: "libero_kitchen_tabletop_manipulation",
        workspace: "kitchen_table",
        arena_category: "kitchen_table",
        arena: Arena::Kitchen,
        table_full_size: [1.0, 1.2, 0.05],
        workspace_offset: [0.0, 0.0, 0.90],
        fixture_z_offset: 0.01 - 0.05,
        scene_xml: "scenes/libero_kitchen_tabletop_base_style.xml",
        floor_style: "gray-ceramic",
        wall_style: "yellow-linen",
        family: "mounted",
        zone_body: "table",
        zone_frame: ZoneFrame::Workspace { site_dz: -0.90 },
        cameras: &[
            ("agentview", [0.6586131746834771, 0.0, 1.6103500240372423], KITCHEN_AGENTVIEW_QUAT),
            ("frontview", [1.0, 0.0, 1.48], [0.56, 0.43, 0.43, 0.56]),
            GALLERY,
            ("paperview", [2.1, 0.535, 2.075], [0.513, 0.353, 0.443, 0.645]),
        ],
    },
    ProblemClass {
        name: "libero_study_tabletop_manipulation",
        workspace: "study_table",
        arena_category: "study_table",
        arena: Arena::Study,
        table_full_size: [1.0, 1.2, 0.05],
        workspace_offset: [-0.2, 0.0, 0.867],
        fixture_z_offset: 0.01 - 0.05,
        scene_xml: "scenes/libero_study_base_style.xml",
        floor_style: "light-gray",
        wall_style: "light-gray-plaster",
        family: "mounted",
        zone_body: "study_table",
        zone_frame: ZoneFrame::Workspace { site_dz: 0.0 },
        cameras: &[
            ("agentview", [0.4586131746834771, 0.0, 1.6103500240372423], KITCHEN_AGENTVIEW_QUAT),
            ("frontview", [1.0, 0.0, 1.48], [0.56, 0.43, 0.43, 0.56]),
            GALLERY,
            ("paperview", [2.1, 0.535, 2.075], [0.513, 0.353, 0.443, 0.645]),
        ],
    },
    ProblemClass {
        name: "libero_living_room_tabletop_manipulation",
        workspace: "living_room_table",
        arena_category: "living_room_table",
        arena: Arena::LivingRoom,
        table_full_size: [0.70, 1.6, 0.024],
        workspace_offset: [0.0, 0.0, 0.41],
        fixture_z_offset: 0.01 - 0.024,
        scene_xml: "scenes/libero_living_room_tabletop_base_style.xml",
        floor_style: "wood-plank",
        wall_style: "light-gray-plaster",
        family: "on_the_ground",
        zone_body: "living_room_table",
        zone_frame: ZoneFrame::Workspace { site_dz: 0.0 },
        cameras: &[
            ("agentview", [0.6065773716836134, 0.0, 0.96], LIVING_AGENTVIEW_QUAT),
            ("frontview", [1.5, 0.0, 0.9], [0.56, 0.43, 0.43, 0.56]),
            GALLERY,
            ("paperview", [2.1, 0.735, 1.875], [0.513, 0.353, 0.443, 0.645]),
        ],
    },
    ProblemClass {
        name: "libero_floor_manipulation",
        workspace: "floor",
        arena_category: "floor",
        arena: Arena::Floor,
        table_full_size: [0.0, 0.0, 0.0],
        workspace_offset: [0.0, 0.0, -0.035],
        fixture_z_offset: -0.025,
        scene_xml: "scenes/libero_floor_base_style.xml",
        floor_style: "light-gray",
        wall_style: "light-gray-plaster",
        family: "on_the_ground",
        zone_body: "floor",
        zone_frame: ZoneFrame::Local,
        cameras: &[
            ("agentview", [0.8965773716836134, 5.216182733499864e-07, 0.65], LIVING_AGENTVIEW_QUAT),
            ("frontview", [1.0, 0.0, 0.65], [0.56, 0.43, 0.43, 0.56]),
            GALLERY,
        ],
    },
];

pub fn problem_class(name: &str) -> Option<&'static ProblemClass> {
    PROBLEM_CLASSES.iter().find(|c| c.name == name)
}

pub(super) const FLOOR_STYLE: &[(&str, &str)] = &[
    ("dark", "dark_floor_texture.png"),
    ("rustic", "rustic_floor.png"),
    ("light-gray", "light-gray-floor-tile.png"),
    ("white-marble", "white_marble_floor.png"),
    ("wood-plank", "seamless_wood_planks_floor.png"),
    ("brown-ceramic", "brown_ceramic_tile.png"),
    ("gray-ceramic", "gray_ceramic_tile.png"),
    ("tile_grigia_caldera", "tile_grigia_caldera_porcelain_floor.png"),
];
pub(super) const WALL_STYLE: &[(&str, &str)] = &[
    ("light-blue", "light_blue_wall.png"),
    ("dark-blue", "dark_blue_wall.png"),
    ("dark-gray-plaster", "dark_gray_plaster.png"),
    ("gray-plaster", "gray_plaster.png"),
    ("dark-green", "dark_green_plaster_wall.png"),
    ("light-gray-plaster", "light-gray-plaster.png"),
    ("ceramic", "ceramic.png"),
    ("white", "white_wall.png"),
    ("yellow-linen", "yellow_linen_wall_texture.png"),
];
