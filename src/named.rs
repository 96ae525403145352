//! Enums with one name per variant, used alike on the command line (the
//! binary parses them with `FromStr` and lists [`NAMES`](Backend::NAMES)),
//! in JSON and in benchmark ids, so that the library needs no command-line
//! crate and a choice has a single spelling everywhere.

/// Declares such an enum: `Variant => "name"`, with a doc line per variant
/// (also the command line's help for it).
#[macro_export]
macro_rules! named_enum {
    ($(#[$m:meta])* pub enum $name:ident { $($(#[doc = $doc:literal])+ $var:ident => $s:literal),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        pub enum $name {
            $($(#[doc = $doc])+ $var),+
        }

        impl $name {
            pub const ALL: &'static [$name] = &[$($name::$var),+];
            /// The names, in the order of [`Self::ALL`].
            pub const NAMES: &'static [&'static str] = &[$($s),+];
            /// One line of help per variant, in the same order.
            pub const HELP: &'static [&'static str] = &[$(concat!($($doc),+)),+];

            pub fn name(self) -> &'static str {
                match self {
                    $($name::$var => $s),+
                }
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl std::str::FromStr for $name {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                match s {
                    $($s => Ok($name::$var),)+
                    _ => Err(format!("`{s}` is not one of {}", Self::NAMES.join(", "))),
                }
            }
        }

        impl serde::Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.name())
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use crate::bench::Workload;
    use crate::reproduce::Preset;
    use crate::simulation::Backend;

    #[test]
    fn names_round_trip_and_bad_names_list_the_choices() {
        for w in Workload::ALL {
            assert_eq!(w.name().parse::<Workload>(), Ok(*w));
            assert_eq!(serde_json::to_value(w).unwrap(), w.name());
        }
        assert_eq!("paper1000".parse::<Workload>(), Ok(Workload::Paper1000));
        assert_eq!("vulkan".parse::<Backend>(), Ok(Backend::Vulkan));
        assert_eq!(Preset::NAMES, ["smoke", "quick", "paper"]);
        let e = "paper-1000".parse::<Workload>().unwrap_err();
        assert!(e.contains("homogeneous, paper1, paper1000, column"), "{e}");
        assert!(Backend::HELP[0].contains("CPU"));
    }
}
