//! The commands of the format. One table gives each command's name and the names of
//! its arguments (as the syntax text calls them); the lookup, the usage lines of
//! messages and the argument counts all come from it.

/// Lists every command once and makes [`Command`] of them.
macro_rules! commands {
    ($($(#[$doc:meta])* $variant:ident = $name:literal [$($field:literal)*],)*) => {
        /// A command of the format.
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub enum Command {
            $($(#[$doc])* $variant,)*
        }

        impl Command {
            /// Every command: the format's, in the order of its syntax text, then the
            /// extensions.
            pub const ALL: &'static [Command] = &[$(Command::$variant,)*];

            /// The command written `text`, if it is one.
            #[inline]
            pub fn lookup(text: &str) -> Option<Command> {
                match text {
                    $($name => Some(Command::$variant),)*
                    _ => None,
                }
            }

            /// The command's name as written, `#` included.
            pub fn name(self) -> &'static str {
                match self {
                    $(Command::$variant => $name,)*
                }
            }

            /// The names of its arguments, in order.
            pub fn fields(self) -> &'static [&'static str] {
                match self {
                    $(Command::$variant => &[$($field),*],)*
                }
            }
        }
    };
}

commands! {
    /// Samples per stratification cell.
    N = "#N" ["n"],
    /// Stratification cells across a pixel.
    Sw = "#SW" ["w"],
    /// Stratification cells down a pixel.
    Sh = "#SH" ["h"],
    /// A thin lens: focal distance and f-number.
    DepthOfField = "#depthoffield" ["fl" "aper"],
    /// Russian roulette's probability of ending a path.
    Russian = "#russian" ["p"],
    /// The image size.
    Resolution = "#resolution" ["w" "h"],
    /// Backward tracing into depositories.
    Backward = "#backward" ["w" "h" "r"],
    /// Bidirectional path tracing.
    Bidirectional = "#bidirectional" [],
    /// Caustic depositories plus regular tracing.
    BackAndReg = "#backandreg" ["w" "h" "r"],
    /// An image texture.
    Texture = "#texture" ["filename"],
    /// A material: both sides' coefficients, emission, transmission and texture.
    Material = "#material" [
        "sdr" "sdg" "sdb" "ssr" "ssg" "ssb" "sn" "er" "eg" "eb" "idr" "idg" "idb" "isr" "isg"
        "isb" "in" "rdr" "rdg" "rdb" "rsr" "rsg" "rsb" "rn" "kt" "ir" "texid"
    ],
    /// The camera.
    Camera = "#camera" ["x" "y" "z" "tx" "ty" "tz" "ux" "uy" "uz" "ha"],
    /// An axis-aligned box.
    ShapeBox = "#shape_box" ["m" "cx" "cy" "cz" "lx" "ly" "lz"],
    /// A sphere.
    ShapeSphere = "#shape_sphere" ["m" "cx" "cy" "cz" "r"],
    /// A sphere, declared as a light.
    ShapeSphereLight = "#shape_spherelight" ["m" "cx" "cy" "cz" "r"],
    /// A vertex: position, normal and texture coordinates.
    Vertex = "#vertex" ["px" "py" "pz" "nx" "ny" "nz" "tu" "tv"],
    /// A triangle of three vertices.
    ShapeTriangle = "#shape_triangle" ["m" "v0" "v1" "v2" "in"],
    /// A triangle, declared as a light.
    ShapeTriangleLight = "#shape_trianglelight" ["m" "v0" "v1" "v2" "in"],
    /// Moves a shape.
    Translate = "#translate" ["s" "dx" "dy" "dz"],
    /// Extension: a triangle mesh from an OBJ or PLY file, as one shape.
    Mesh = "#mesh" ["path" "m" "in"],
    /// Extension: a mesh, declared as a light.
    MeshLight = "#meshlight" ["path" "m" "in"],
}

impl Command {
    /// How many commands there are.
    pub const COUNT: usize = Command::ALL.len();

    /// Whether the command extends the format (it is not in its syntax text).
    pub fn is_extension(self) -> bool {
        matches!(self, Command::Mesh | Command::MeshLight)
    }

    /// The usage line of messages about missing arguments, e.g.
    /// `#vertex px py pz nx ny nz tu tv`.
    pub fn usage(self) -> String {
        let mut s = self.name().to_string();
        for f in self.fields() {
            s.push(' ');
            s.push_str(f);
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_command_is_found_by_its_name() {
        for (i, &c) in Command::ALL.iter().enumerate() {
            assert_eq!(c as usize, i, "{}", c.name());
            assert_eq!(Command::lookup(c.name()), Some(c));
        }
        assert_eq!(Command::COUNT, 21);
        assert_eq!(Command::ALL.iter().filter(|c| c.is_extension()).count(), 2);
        assert_eq!(Command::Material.fields().len(), 27);
        assert_eq!(Command::lookup("#Material"), None);
        assert_eq!(Command::Vertex.usage(), "#vertex px py pz nx ny nz tu tv");
    }
}
