//! Number formatting as RounD writes it: 4 decimals for measured values, the shortest exact
//! form for metadata that needs full precision.

/// Appends `value` with exactly 4 decimals, like `format!("{value:.4}")` (a negative value
/// that rounds to zero keeps its sign, "-0.0000", as C's and Python's `%.4f` do).
pub fn write_fixed4(out: &mut Vec<u8>, value: f64) {
    let scaled = (value * 1e4).abs();
    if !value.is_finite() || scaled >= FAST_ROUND_LIMIT {
        out.extend_from_slice(format!("{value:.4}").as_bytes());
        return;
    }
    let units = round_half_away(scaled);
    if value.is_sign_negative() {
        out.push(b'-');
    }
    // The whole part through itoa (two digits a step), then the four decimals.
    let mut whole = itoa::Buffer::new();
    out.extend_from_slice(whole.format(units / 10_000).as_bytes());
    let fraction = (units % 10_000) as u16;
    out.extend_from_slice(&[
        b'.',
        b'0' + (fraction / 1000) as u8,
        b'0' + (fraction / 100 % 10) as u8,
        b'0' + (fraction / 10 % 10) as u8,
        b'0' + (fraction % 10) as u8,
    ]);
}

/// Below 2^52 every f64 has a fractional part that subtracting its integer part gives exactly.
const FAST_ROUND_LIMIT: f64 = 4_503_599_627_370_496.0;

/// `x.round() as u64` for `0 <= x < FAST_ROUND_LIMIT`, without the call into libm that
/// `f64::round` costs on the baseline x86-64 target: the cast truncates, and the exact
/// remainder decides (halves away from zero, as `round` does).
fn round_half_away(x: f64) -> u64 {
    let whole = x as u64;
    whole + u64::from(x - whole as f64 >= 0.5)
}

/// Appends `value` in its shortest form that reads back exactly.
pub fn write_shortest(out: &mut Vec<u8>, value: f64) {
    out.extend_from_slice(format!("{value}").as_bytes());
}

/// Appends `value` with `decimals` decimals (4 goes through [`write_fixed4`], the writer of
/// roundview's own files).
pub fn write_fixed(out: &mut Vec<u8>, value: f64, decimals: u8) {
    if decimals == 4 {
        write_fixed4(out, value);
    } else {
        let decimals = usize::from(decimals);
        out.extend_from_slice(format!("{value:.decimals$}").as_bytes());
    }
}

/// Appends `value` as Python's `repr(float)` spells it (and so pandas' `to_csv`): the
/// shortest digits that read back exactly, in positional notation with at least one decimal
/// when the decimal exponent lies in -4..16, else as `d.ddde-05` / `de+16` (CPython's
/// `float_repr_style` "short", `PyOS_double_to_string` with mode 'r').
pub fn write_python_repr(out: &mut Vec<u8>, value: f64) {
    if !value.is_finite() {
        let text = if value.is_nan() {
            "nan"
        } else if value > 0.0 {
            "inf"
        } else {
            "-inf"
        };
        out.extend_from_slice(text.as_bytes());
        return;
    }
    // Rust's `{:e}` gives the same shortest digits: `-1.2345e-5`.
    let scientific = format!("{value:e}");
    let (mantissa, exponent) = scientific.split_once('e').unwrap_or((&scientific, "0"));
    let exponent: i32 = exponent.parse().unwrap_or(0);
    let (sign, mantissa) = match mantissa.strip_prefix('-') {
        Some(rest) => ("-", rest),
        None => ("", mantissa),
    };
    let digits: String = mantissa.chars().filter(char::is_ascii_digit).collect();
    out.extend_from_slice(sign.as_bytes());
    if (-4..16).contains(&exponent) {
        let point = exponent + 1;
        if point <= 0 {
            out.extend_from_slice(b"0.");
            out.extend(std::iter::repeat_n(b'0', (-point) as usize));
            out.extend_from_slice(digits.as_bytes());
        } else {
            let point = point as usize;
            let whole = &digits[..point.min(digits.len())];
            out.extend_from_slice(whole.as_bytes());
            out.extend(std::iter::repeat_n(
                b'0',
                point.saturating_sub(digits.len()),
            ));
            out.push(b'.');
            match &digits.get(point..) {
                Some(fraction) if !fraction.is_empty() => {
                    out.extend_from_slice(fraction.as_bytes())
                }
                _ => out.push(b'0'),
            }
        }
    } else {
        out.extend_from_slice(&digits.as_bytes()[..1]);
        if digits.len() > 1 {
            out.push(b'.');
            out.extend_from_slice(&digits.as_bytes()[1..]);
        }
        let exponent_sign = if exponent < 0 { '-' } else { '+' };
        out.extend_from_slice(format!("e{exponent_sign}{:02}", exponent.abs()).as_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixed4(v: f64) -> String {
        let mut out = Vec::new();
        write_fixed4(&mut out, v);
        String::from_utf8(out).unwrap()
    }

    #[test]
    fn fixed4_matches_std_formatting_on_four_decimal_inputs() {
        for text in [
            "0.0000",
            "-0.0000",
            "81.5473",
            "-46.9400",
            "359.9999",
            "0.0001",
            "-0.0001",
            "12345.6789",
            "-3.1000",
            "7.0000",
        ] {
            let v: f64 = text.parse().unwrap();
            assert_eq!(fixed4(v), text);
            assert_eq!(fixed4(v), format!("{v:.4}"));
        }
    }

    #[test]
    fn fixed4_rounds_like_std_away_from_ties() {
        for v in [
            1.23456,
            -1.23456,
            0.00004,
            -0.00004,
            99.99996,
            1e9 + 0.12345,
        ] {
            assert_eq!(fixed4(v), format!("{v:.4}"), "{v}");
        }
    }

    #[test]
    fn round_half_away_is_round() {
        let edges = [
            0.0,
            0.5,
            1.5,
            2.5,
            0.49999999999999994,
            1.4999999999999998,
            4.5e15,
        ];
        let mut state = 0x9E37_79B9_7F4A_7C15_u64;
        let random = (0..200_000).map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            // Magnitudes from 1e-6 to about 1e15, fractions of every kind.
            (state >> 11) as f64 / (1u64 << 53) as f64 * 10f64.powi((state % 22) as i32 - 6)
        });
        for x in edges.into_iter().chain(random) {
            assert_eq!(round_half_away(x), x.round() as u64, "{x:e}");
        }
    }

    #[test]
    fn shortest_reads_back_exactly() {
        for v in [0.0101362, 25.0, 50.765839, 294176.5] {
            let mut out = Vec::new();
            write_shortest(&mut out, v);
            let back: f64 = String::from_utf8(out).unwrap().parse().unwrap();
            assert_eq!(back, v);
        }
    }
}
