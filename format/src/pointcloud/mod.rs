//! Point-cloud preparation: crop box, optional voxel downsampling, farthest point sampling to N points in
//! FPS order (so every prefix of a stored cloud is itself an FPS subsample).

mod fps;
mod voxel;

pub use fps::{farthest_point_sampling, farthest_point_sampling_reference};
pub use voxel::voxel_downsample;

use serde::{Deserialize, Serialize};

use crate::episode::PointCloud;

/// An axis-aligned box; points outside it are dropped.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CropBox {
    /// Lower corner (metres).
    pub min: [f32; 3],
    /// Upper corner (metres).
    pub max: [f32; 3],
}

impl CropBox {
    /// True when `p` lies inside the box (bounds included).
    pub fn contains(&self, p: &[f32; 3]) -> bool {
        (0..3).all(|k| p[k] >= self.min[k] && p[k] <= self.max[k])
    }
}

/// How clouds are prepared for a dataset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CloudOptions {
    /// Points per stored cloud (N).
    pub points: usize,
    /// Crop box, applied first.
    pub crop: Option<CropBox>,
    /// Voxel edge length in metres, applied after cropping.
    pub voxel: Option<f32>,
}

/// A cloud ready for a shard: exactly N points in FPS order.
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedCloud {
    /// N positions; when fewer real points exist they repeat cyclically in FPS order.
    pub xyz: Vec<[f32; 3]>,
    /// N colours, when the source cloud has them.
    pub rgb: Option<Vec<[u8; 3]>>,
    /// Number of distinct real points (at most N).
    pub count: usize,
}

/// Crops, downsamples and FPS-orders one cloud.
pub fn prepare(cloud: &PointCloud, options: &CloudOptions) -> PreparedCloud {
    let keep: Vec<usize> = match &options.crop {
        Some(b) => (0..cloud.len())
            .filter(|&i| b.contains(&cloud.xyz[i]))
            .collect(),
        None => (0..cloud.len()).collect(),
    };
    let mut xyz: Vec<[f32; 3]> = keep.iter().map(|&i| cloud.xyz[i]).collect();
    let mut rgb: Option<Vec<[u8; 3]>> = cloud
        .rgb
        .as_ref()
        .map(|c| keep.iter().map(|&i| c[i]).collect());
    if let Some(size) = options.voxel {
        let (x, c) = voxel_downsample(&xyz, rgb.as_deref(), size);
        xyz = x;
        rgb = c;
    }
    let n = options.points;
    let order = farthest_point_sampling(&xyz, n.min(xyz.len()), 0);
    let count = order.len();
    let pick = |k: usize| order[k % count] as usize;
    if count == 0 {
        return PreparedCloud {
            xyz: vec![[0.0; 3]; n],
            rgb: rgb.map(|_| vec![[0; 3]; n]),
            count: 0,
        };
    }
    PreparedCloud {
        xyz: (0..n).map(|k| xyz[pick(k)]).collect(),
        rgb: rgb.map(|c| (0..n).map(|k| c[pick(k)]).collect()),
        count,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize) -> PointCloud {
        let xyz = (0..n)
            .map(|i| {
                [
                    (i % 10) as f32 * 0.1,
                    ((i / 10) % 10) as f32 * 0.1,
                    (i / 100) as f32 * 0.1,
                ]
            })
            .collect();
        PointCloud { xyz, rgb: None }
    }

    #[test]
    fn crop_then_fps_to_n() {
        let c = grid(1000);
        let o = CloudOptions {
            points: 16,
            crop: Some(CropBox {
                min: [0.0, 0.0, 0.0],
                max: [0.45, 0.45, 0.45],
            }),
            voxel: None,
        };
        let p = prepare(&c, &o);
        assert_eq!(p.xyz.len(), 16);
        assert_eq!(p.count, 16);
        assert!(p.xyz.iter().all(|q| q.iter().all(|v| *v <= 0.45)));
        // The first point is the first kept point; the second is the farthest corner of the cropped cube.
        assert_eq!(p.xyz[0], [0.0, 0.0, 0.0]);
        assert!((p.xyz[1][0] - 0.4).abs() < 1e-6 && (p.xyz[1][2] - 0.4).abs() < 1e-6);
    }

    #[test]
    fn small_clouds_repeat_in_fps_order() {
        let c = PointCloud {
            xyz: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.4, 0.0, 0.0]],
            rgb: Some(vec![[1, 1, 1], [2, 2, 2], [3, 3, 3]]),
        };
        let p = prepare(
            &c,
            &CloudOptions {
                points: 5,
                crop: None,
                voxel: None,
            },
        );
        assert_eq!(p.count, 3);
        let xs: Vec<f32> = p.xyz.iter().map(|q| q[0]).collect();
        assert_eq!(xs, vec![0.0, 1.0, 0.4, 0.0, 1.0]);
        assert_eq!(p.rgb.unwrap()[2], [3, 3, 3]);
    }

    #[test]
    fn empty_after_crop_gives_zero_count() {
        let p = prepare(
            &grid(10),
            &CloudOptions {
                points: 4,
                crop: Some(CropBox {
                    min: [5.0; 3],
                    max: [6.0; 3],
                }),
                voxel: None,
            },
        );
        assert_eq!(p.count, 0);
        assert_eq!(p.xyz.len(), 4);
    }
}
