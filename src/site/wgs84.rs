//! Where a recording lies on the earth: its recordingMeta's latitude, longitude and UTM
//! origin, and the WGS84 position of a point of its local frame (the tracks' x and y are UTM
//! easting and northing minus the UTM origin, in the zone of latLocation/lonLocation).

/// How a recording's local frame lies on the earth (its recordingMeta fields).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Georeference {
    /// latLocation, degrees.
    pub lat_deg: f64,
    /// lonLocation, degrees.
    pub lon_deg: f64,
    /// xUtmOrigin, m.
    pub x_utm_origin_m: f64,
    /// yUtmOrigin, m.
    pub y_utm_origin_m: f64,
}

impl Georeference {
    /// The WGS84 latitude and longitude (degrees) of a point of the recording's local frame:
    /// the inverse of the geo-referenced reading, to 0.1 mm (for writing maps). The utm
    /// crate's own inverse is off by centimetres, so the forward projection is inverted by
    /// Newton's method from it.
    pub fn to_wgs84(&self, [x_m, y_m]: [f64; 2]) -> (f64, f64) {
        let zone = utm::lat_lon_to_zone_number(self.lat_deg, self.lon_deg);
        let (easting, northing) = (x_m + self.x_utm_origin_m, y_m + self.y_utm_origin_m);
        let letter = utm::lat_to_zone_letter(self.lat_deg).unwrap_or('N');
        let (mut lat, mut lon) = utm::wsg84_utm_to_lat_lon(easting, northing, zone, letter)
            .unwrap_or((self.lat_deg, self.lon_deg));
        let step = 1e-7;
        for _ in 0..4 {
            let [e0, n0] = northern_utm(lat, lon, zone);
            let [e_lat, n_lat] = northern_utm(lat + step, lon, zone);
            let [e_lon, n_lon] = northern_utm(lat, lon + step, zone);
            let (a, b) = ((e_lat - e0) / step, (e_lon - e0) / step);
            let (c, d) = ((n_lat - n0) / step, (n_lon - n0) / step);
            let (de, dn) = (easting - e0, northing - n0);
            let det = a * d - b * c;
            lat += (d * de - b * dn) / det;
            lon += (a * dn - c * de) / det;
        }
        (lat, lon)
    }
}

/// [`Georeference::to_wgs84`] for many points near the recording's origin: its second-order
/// expansion about (0, 0), within 0.05 mm of it up to [`EXPANSION_RADIUS_M`] from the origin
/// (the neglected terms grow as the distance cubed over the earth's radius squared), and
/// `to_wgs84` itself beyond. Converting every road user at every frame this way costs a few
/// multiplications instead of a projection series and its Newton inversion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalWgs84 {
    georeference: Georeference,
    /// Latitude, then longitude: the value at the origin and the terms in x, y, x², x·y, y²
    /// (degrees, metres).
    terms: [[f64; 6]; 2],
}

/// How far from the origin, in m, [`LocalWgs84`] uses its expansion.
pub const EXPANSION_RADIUS_M: f64 = 1_000.0;

/// The spacing, in m, of the points the expansion's derivatives are taken from.
const STENCIL_M: f64 = 250.0;

impl LocalWgs84 {
    /// The expansion of `georeference`'s conversion about its origin, from central
    /// differences over a 3 x 3 stencil of exact conversions.
    pub fn new(georeference: Georeference) -> LocalWgs84 {
        let h = STENCIL_M;
        let at = |i: f64, j: f64| {
            let (lat, lon) = georeference.to_wgs84([i * h, j * h]);
            [lat, lon]
        };
        let (c, e, w, n, s) = (at(0., 0.), at(1., 0.), at(-1., 0.), at(0., 1.), at(0., -1.));
        let (ne, nw, se, sw) = (at(1., 1.), at(-1., 1.), at(1., -1.), at(-1., -1.));
        let terms = std::array::from_fn(|k| {
            [
                c[k],
                (e[k] - w[k]) / (2.0 * h),
                (n[k] - s[k]) / (2.0 * h),
                (e[k] - 2.0 * c[k] + w[k]) / (2.0 * h * h),
                (ne[k] - se[k] - nw[k] + sw[k]) / (4.0 * h * h),
                (n[k] - 2.0 * c[k] + s[k]) / (2.0 * h * h),
            ]
        });
        LocalWgs84 {
            georeference,
            terms,
        }
    }

    /// The WGS84 latitude and longitude (degrees) of a point of the local frame.
    pub fn to_wgs84(&self, [x, y]: [f64; 2]) -> (f64, f64) {
        if x.hypot(y) > EXPANSION_RADIUS_M {
            return self.georeference.to_wgs84([x, y]);
        }
        let [lat, lon] = self.terms.map(|[c, dx, dy, dxx, dxy, dyy]| {
            c + x * (dx + x * dxx + y * dxy) + y * (dy + y * dyy)
        });
        (lat, lon)
    }
}

/// UTM easting and northing of a point in `zone`, northern hemisphere (negative northings
/// south of the equator, as Lanelet2's `UtmProjector` gives them for an origin north of it).
pub(crate) fn northern_utm(lat: f64, lon: f64, zone: u8) -> [f64; 2] {
    // The utm crate adds the southern false northing at latitudes <= 0; northings are odd
    // in latitude and eastings even, so the southern half is the mirror of the northern.
    let (northing, easting, _) = utm::to_utm_wgs84(lat.abs().max(f64::MIN_POSITIVE), lon, zone);
    [easting, northing.copysign(lat)]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The expansion against the exact conversion, on rings out to its radius and beyond
    /// (where it hands over to the exact one), at Neuweiler and far from the zone's meridian.
    #[test]
    fn local_expansion_agrees_with_the_exact_conversion_to_a_fraction_of_a_millimetre() {
        let neuweiler = crate::site::Site::neuweiler().georeference();
        let (n, e, _) = utm::to_utm_wgs84(64.1, 29.8, 35);
        let far_north_at_a_zone_edge = Georeference {
            lat_deg: 64.1,
            lon_deg: 29.8,
            x_utm_origin_m: e - 120.0,
            y_utm_origin_m: n + 80.0,
        };
        for georeference in [neuweiler, far_north_at_a_zone_edge] {
            let local = LocalWgs84::new(georeference);
            let metres_per_degree = 111_320.0;
            for radius in [0.0, 10.0, 150.0, 600.0, 999.0, 1_500.0, 2_500.0] {
                for step in 0..24 {
                    let angle = f64::from(step) * std::f64::consts::PI / 12.0;
                    let point = [radius * angle.cos(), radius * angle.sin()];
                    let (lat, lon) = local.to_wgs84(point);
                    let (exact_lat, exact_lon) = georeference.to_wgs84(point);
                    let error_m = ((lat - exact_lat) * metres_per_degree).hypot(
                        (lon - exact_lon) * metres_per_degree * exact_lat.to_radians().cos(),
                    );
                    assert!(error_m < 5e-5, "{radius} m at {angle}: {error_m} m");
                }
            }
        }
    }
}
