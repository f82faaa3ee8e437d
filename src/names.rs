//! Enumerations whose values have one name each in the scenario files, the
//! outputs and the messages: the name is written once, in [`named_enum!`],
//! and parsing, printing, `NAMES` (for the key table and the JSON Schema)
//! and serde all read it.

/// A choice with a name per value.
pub trait Named: Sized + Copy + 'static {
    /// Every name, in declaration order.
    const NAMES: &'static [&'static str];
    /// The name of this value.
    fn name(self) -> &'static str;
    /// The value of a name.
    fn from_name(name: &str) -> Option<Self>;
}

/// Reads a [`Named`] value from its name: any other type is "expected a
/// string", any other name is an unknown variant listing the names.
/// (serde's derived enum reads a number as a unit variant and said so:
/// "invalid type: unit variant, expected string only".)
pub fn deserialize_named<'de, T: Named, D: serde::Deserializer<'de>>(d: D) -> Result<T, D::Error> {
    let name = <String as serde::Deserialize>::deserialize(d)?;
    T::from_name(&name).ok_or_else(|| serde::de::Error::unknown_variant(&name, T::NAMES))
}

/// Defines an enum of unit variants, each with its name (`Variant = "name"`):
/// [`Named`], `Display` and serde (as the name).
macro_rules! named_enum {
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident {
            $($(#[$vmeta:meta])* $variant:ident = $text:literal,)+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
        $vis enum $name {
            $($(#[$vmeta])* #[serde(rename = $text)] $variant,)+
        }

        impl $name {
            /// The name of this value.
            pub const fn name(self) -> &'static str {
                match self {
                    $($name::$variant => $text,)+
                }
            }
        }

        impl $crate::names::Named for $name {
            const NAMES: &'static [&'static str] = &[$($text),+];
            fn name(self) -> &'static str {
                $name::name(self)
            }
            fn from_name(name: &str) -> Option<$name> {
                match name {
                    $($text => Some($name::$variant),)+
                    _ => None,
                }
            }
        }

        impl<'de> serde::Deserialize<'de> for $name {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                $crate::names::deserialize_named(d)
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}
pub(crate) use named_enum;
