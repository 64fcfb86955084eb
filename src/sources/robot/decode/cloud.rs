//! Points out of a `sensor_msgs/PointCloud2`, whatever its field layout, byte order and `point_step`.

use super::DecodeError;
use super::messages::{PointCloud2, PointField};
use crate::episode::PointCloud;

/// `sensor_msgs/PointField` data types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointFieldType {
    /// 1: int8.
    Int8,
    /// 2: uint8.
    Uint8,
    /// 3: int16.
    Int16,
    /// 4: uint16.
    Uint16,
    /// 5: int32.
    Int32,
    /// 6: uint32.
    Uint32,
    /// 7: float32.
    Float32,
    /// 8: float64.
    Float64,
}

impl PointFieldType {
    /// The type of a `datatype` code.
    pub fn from_code(code: u8) -> Option<Self> {
        use PointFieldType::*;
        Some(match code {
            1 => Int8,
            2 => Uint8,
            3 => Int16,
            4 => Uint16,
            5 => Int32,
            6 => Uint32,
            7 => Float32,
            8 => Float64,
            _ => return None,
        })
    }
    /// Size in bytes.
    pub fn size(self) -> usize {
        use PointFieldType::*;
        match self {
            Int8 | Uint8 => 1,
            Int16 | Uint16 => 2,
            Int32 | Uint32 | Float32 => 4,
            Float64 => 8,
        }
    }
}

/// Where one scalar of a point lives.
#[derive(Debug, Clone, Copy)]
struct Slot {
    offset: usize,
    ty: PointFieldType,
}

impl Slot {
    #[inline]
    fn read(self, point: &[u8], big: bool) -> f64 {
        let b = &point[self.offset..self.offset + self.ty.size()];
        macro_rules! num {
            ($t:ty, $n:literal) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(b);
                if big {
                    <$t>::from_be_bytes(a) as f64
                } else {
                    <$t>::from_le_bytes(a) as f64
                }
            }};
        }
        match self.ty {
            PointFieldType::Int8 => b[0] as i8 as f64,
            PointFieldType::Uint8 => b[0] as f64,
            PointFieldType::Int16 => num!(i16, 2),
            PointFieldType::Uint16 => num!(u16, 2),
            PointFieldType::Int32 => num!(i32, 4),
            PointFieldType::Uint32 => num!(u32, 4),
            PointFieldType::Float32 => num!(f32, 4),
            PointFieldType::Float64 => num!(f64, 8),
        }
    }
    #[inline]
    fn read_u32(self, point: &[u8], big: bool) -> u32 {
        let mut a = [0u8; 4];
        a.copy_from_slice(&point[self.offset..self.offset + 4]);
        if big {
            u32::from_be_bytes(a)
        } else {
            u32::from_le_bytes(a)
        }
    }
}

fn slot(cloud: &PointCloud2, f: &PointField) -> Result<Slot, DecodeError> {
    let ty = PointFieldType::from_code(f.datatype).ok_or_else(|| {
        DecodeError::new(
            "fields.datatype",
            0,
            format!(
                "field `{}` has datatype {}, expected 1 (INT8) .. 8 (FLOAT64)",
                f.name, f.datatype
            ),
        )
    })?;
    let end = f.offset as usize + ty.size();
    if end > cloud.point_step as usize {
        return Err(DecodeError::new(
            "fields.offset",
            0,
            format!(
                "field `{}` at offset {} ({} bytes) ends past point_step {}",
                f.name,
                f.offset,
                ty.size(),
                cloud.point_step
            ),
        ));
    }
    Ok(Slot {
        offset: f.offset as usize,
        ty,
    })
}

/// The points of `cloud` as `xyz` (f32, in the cloud's frame), with colours from an `rgb`/`rgba` field
/// (packed float32 or uint32, 0x00RRGGBB) or separate `r`, `g`, `b` fields when present. Points with a
/// non-finite coordinate (invalid depth in organised clouds) are dropped.
pub fn decode_points(cloud: &PointCloud2) -> Result<PointCloud, DecodeError> {
    let find = |name: &str| cloud.fields.iter().find(|f| f.name == name);
    let mut xyz_slots = [None; 3];
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        let f = find(axis).ok_or_else(|| {
            let names: Vec<&str> = cloud.fields.iter().map(|f| f.name.as_str()).collect();
            DecodeError::new(
                "fields",
                0,
                format!(
                    "PointCloud2 has no field `{axis}` (it has: {}); expected x, y and z",
                    if names.is_empty() {
                        "none".to_string()
                    } else {
                        names.join(", ")
                    }
                ),
            )
        })?;
        xyz_slots[k] = Some(slot(cloud, f)?);
    }
    let [Some(sx), Some(sy), Some(sz)] = xyz_slots else {
        unreachable!("all three slots were set above")
    };
    let packed = match find("rgb").or_else(|| find("rgba")) {
        Some(f) if matches!(f.datatype, 6 | 7) => Some(slot(cloud, f)?),
        _ => None,
    };
    let channels = match (find("r"), find("g"), find("b")) {
        (Some(r), Some(g), Some(b)) if packed.is_none() => {
            Some([slot(cloud, r)?, slot(cloud, g)?, slot(cloud, b)?])
        }
        _ => None,
    };

    let step = cloud.point_step as usize;
    let (width, height) = (cloud.width as usize, cloud.height as usize);
    let row_step = cloud.row_step as usize;
    if step == 0 && width * height > 0 {
        return Err(DecodeError::new(
            "point_step",
            0,
            "point_step is 0 for a non-empty cloud",
        ));
    }
    if width * step > row_step && height > 0 {
        return Err(DecodeError::new(
            "row_step",
            0,
            format!("row_step {row_step} is less than width {width} x point_step {step}"),
        ));
    }
    // Checked: the sizes are the message's own u32 fields, whose products can overflow.
    let needed = if height == 0 {
        Some(0)
    } else {
        (height - 1)
            .checked_mul(row_step)
            .and_then(|a| a.checked_add(width.checked_mul(step)?))
    };
    let needed = needed.unwrap_or(usize::MAX);
    if cloud.data.len() < needed {
        return Err(DecodeError::new(
            "data",
            0,
            format!(
                "{} bytes of point data, {height} rows x {width} points (row_step {row_step}, point_step {step}) need {needed}",
                cloud.data.len()
            ),
        ));
    }
    let big = cloud.is_bigendian;
    let mut xyz = Vec::with_capacity(width * height);
    let mut rgb =
        (packed.is_some() || channels.is_some()).then(|| Vec::with_capacity(width * height));
    for row in 0..height {
        let row_bytes = &cloud.data[row * row_step..row * row_step + width * step];
        for point in row_bytes.chunks_exact(step) {
            let p = [
                sx.read(point, big) as f32,
                sy.read(point, big) as f32,
                sz.read(point, big) as f32,
            ];
            if !p.iter().all(|v| v.is_finite()) {
                continue;
            }
            xyz.push(p);
            if let Some(out) = &mut rgb {
                let c = if let Some(s) = packed {
                    let v = s.read_u32(point, big);
                    [(v >> 16) as u8, (v >> 8) as u8, v as u8]
                } else if let Some([r, g, b]) = channels {
                    [r, g, b].map(|s| s.read(point, big).clamp(0.0, 255.0) as u8)
                } else {
                    unreachable!("rgb is only allocated with a colour field")
                };
                out.push(c);
            }
        }
    }
    Ok(PointCloud { xyz, rgb })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sources::robot::decode::Header;

    fn field(name: &str, offset: u32, datatype: u8) -> PointField {
        PointField {
            name: name.into(),
            offset,
            datatype,
            count: 1,
        }
    }

    #[test]
    fn big_endian_float64_with_padding_and_rgb() {
        // point_step 36: [pad 4][z f64][x f64][y f64][rgb u32][pad 4]
        let pts = [[1.0f64, 2.0, 3.0], [-0.5, 0.25, f64::NAN], [4.0, 5.0, 6.0]];
        let mut data = Vec::new();
        for p in pts {
            data.extend([0u8; 4]);
            data.extend(p[2].to_be_bytes());
            data.extend(p[0].to_be_bytes());
            data.extend(p[1].to_be_bytes());
            data.extend(0x00ff8010u32.to_be_bytes());
            data.extend([0u8; 4]);
        }
        let cloud = PointCloud2 {
            header: Header::default(),
            height: 1,
            width: 3,
            fields: vec![
                field("z", 4, 8),
                field("x", 12, 8),
                field("y", 20, 8),
                field("rgb", 28, 6),
            ],
            is_bigendian: true,
            point_step: 36,
            row_step: 108,
            data,
            is_dense: false,
        };
        let pc = decode_points(&cloud).unwrap();
        assert_eq!(pc.xyz, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        assert_eq!(pc.rgb.unwrap(), vec![[255, 128, 16]; 2]);
    }

    #[test]
    fn organised_int16_cloud_with_row_padding() {
        // 2 rows x 2 points, int16 millimetres... as raw integers; row_step 10 (2 bytes of row padding).
        let mut data = Vec::new();
        for row in 0..2i16 {
            for col in 0..2i16 {
                for v in [row, col, -7] {
                    data.extend(v.to_le_bytes());
                }
                data.extend([0u8; 0]);
            }
            data.extend([0xAA, 0xAA]);
        }
        let cloud = PointCloud2 {
            header: Header::default(),
            height: 2,
            width: 2,
            fields: vec![field("x", 0, 3), field("y", 2, 3), field("z", 4, 3)],
            is_bigendian: false,
            point_step: 4 + 2,
            row_step: 14,
            data,
            is_dense: true,
        };
        let pc = decode_points(&cloud).unwrap();
        assert_eq!(
            pc.xyz,
            vec![
                [0.0, 0.0, -7.0],
                [0.0, 1.0, -7.0],
                [1.0, 0.0, -7.0],
                [1.0, 1.0, -7.0]
            ]
        );
        assert!(pc.rgb.is_none());
    }

    #[test]
    fn missing_xyz_and_short_data_are_named() {
        let mut cloud = PointCloud2 {
            header: Header::default(),
            height: 1,
            width: 2,
            fields: vec![field("x", 0, 7), field("y", 4, 7), field("intensity", 8, 7)],
            is_bigendian: false,
            point_step: 12,
            row_step: 24,
            data: vec![0; 24],
            is_dense: true,
        };
        let e = decode_points(&cloud).unwrap_err().to_string();
        assert!(e.contains("no field `z`") && e.contains("intensity"), "{e}");
        cloud.fields[2].name = "z".into();
        cloud.data.truncate(20);
        let e = decode_points(&cloud).unwrap_err().to_string();
        assert!(e.contains("20 bytes"), "{e}");
        cloud.fields[2].offset = 10;
        assert!(
            decode_points(&cloud)
                .unwrap_err()
                .to_string()
                .contains("point_step")
        );
    }

    #[test]
    fn huge_claimed_sizes_are_an_error_before_allocating() {
        // 4 billion rows of 4 GiB each claimed by a 24-byte message: refused before the point buffers are
        // sized from width x height.
        let cloud = PointCloud2 {
            header: Header::default(),
            height: u32::MAX,
            width: 1,
            fields: vec![field("x", 0, 7), field("y", 4, 7), field("z", 8, 7)],
            is_bigendian: false,
            point_step: 12,
            row_step: u32::MAX,
            data: vec![0; 24],
            is_dense: true,
        };
        let e = decode_points(&cloud).unwrap_err().to_string();
        assert!(e.contains("24 bytes of point data"), "{e}");
    }
}
