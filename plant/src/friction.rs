//! The true friction of the road, mu_act(s): piecewise constant along the arc length.

use serde::{Deserialize, Serialize};

use model::error::{ConfigError, check};

/// One piece of the friction map: `mu` holds from `s_start` until the next piece starts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionPiece {
    /// Arc length where the piece starts, m.
    pub s_start: f64,
    /// Tyre-road friction coefficient, dimensionless, in (0, 2].
    pub mu: f64,
}

/// mu_act(s). Before the first piece the first piece's value holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionMap {
    pub pieces: Vec<FrictionPiece>,
}

impl FrictionMap {
    /// The same friction everywhere.
    pub fn uniform(mu: f64) -> Self {
        Self {
            pieces: vec![FrictionPiece { s_start: 0.0, mu }],
        }
    }

    /// mu_act at arc length `s` (m).
    #[inline]
    pub fn at(&self, s: f64) -> f64 {
        let i = self.pieces.iter().rposition(|p| p.s_start <= s).unwrap_or(0);
        self.pieces.get(i).map_or(f64::NAN, |p| p.mu)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.pieces.is_empty() {
            return Err(ConfigError::new("pieces", "needs at least one piece"));
        }
        let mut previous = f64::NEG_INFINITY;
        for (i, piece) in self.pieces.iter().enumerate() {
            check::finite(&format!("pieces[{i}].s_start"), piece.s_start)?;
            check::friction(&format!("pieces[{i}].mu"), piece.mu)?;
            if piece.s_start <= previous {
                return Err(ConfigError::new(
                    format!("pieces[{i}].s_start"),
                    format!(
                        "pieces must start in increasing order of s, {} after {previous}",
                        piece.s_start
                    ),
                ));
            }
            previous = piece.s_start;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn piecewise_lookup() {
        let map = FrictionMap {
            pieces: vec![
                FrictionPiece {
                    s_start: 0.0,
                    mu: 0.9,
                },
                FrictionPiece {
                    s_start: 20.0,
                    mu: 0.5,
                },
            ],
        };
        assert_eq!(map.at(-3.0), 0.9);
        assert_eq!(map.at(19.9), 0.9);
        assert_eq!(map.at(20.0), 0.5);
        assert_eq!(map.at(1e6), 0.5);
    }

    #[test]
    fn validation_names_the_piece() {
        let mut map = FrictionMap::uniform(2.5);
        assert_eq!(map.validate().unwrap_err().field, "pieces[0].mu");
        map = FrictionMap {
            pieces: vec![
                FrictionPiece {
                    s_start: 5.0,
                    mu: 0.9,
                },
                FrictionPiece {
                    s_start: 5.0,
                    mu: 0.5,
                },
            ],
        };
        assert_eq!(map.validate().unwrap_err().field, "pieces[1].s_start");
        map.pieces.clear();
        assert_eq!(map.validate().unwrap_err().field, "pieces");
    }
}
