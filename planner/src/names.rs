//! The scenario-file spelling of the unit enums that settings select (`"segment"`, `"exact"`…).

/// Implements `as_str` and `Display` with the serde (kebab-case) spelling of a unit enum: the
/// settings enums of this crate and of `sim` (exported for it, not part of the API).
#[doc(hidden)]
#[macro_export]
macro_rules! toml_names {
    ($ty:ty { $($variant:ident => $name:literal),* $(,)? }) => {
        impl $ty {
            /// The spelling used in scenario files.
            pub fn as_str(&self) -> &'static str {
                match self {
                    $(<$ty>::$variant => $name),*
                }
            }
        }
        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}
