//! Voxel-grid downsampling: one point per occupied voxel, the mean of the points inside it.

/// Averages the points (and colours) of each occupied voxel of edge `size` metres.
///
/// The output is ordered by voxel coordinates (x, then y, then z), so it is deterministic.
pub fn voxel_downsample(
    xyz: &[[f32; 3]],
    rgb: Option<&[[u8; 3]]>,
    size: f32,
) -> (Vec<[f32; 3]>, Option<Vec<[u8; 3]>>) {
    if xyz.is_empty() || size <= 0.0 || !size.is_finite() {
        return (xyz.to_vec(), rgb.map(<[_]>::to_vec));
    }
    let inv = 1.0 / f64::from(size);
    let key =
        |p: &[f32; 3]| -> [i64; 3] { [0, 1, 2].map(|k| (f64::from(p[k]) * inv).floor() as i64) };
    let mut order: Vec<(usize, [i64; 3])> =
        xyz.iter().enumerate().map(|(i, p)| (i, key(p))).collect();
    order.sort_by_key(|&(i, k)| (k, i));
    let mut out = Vec::new();
    let mut colours = rgb.map(|_| Vec::new());
    let mut start = 0;
    while start < order.len() {
        let k = order[start].1;
        let mut end = start;
        let mut sum = [0.0f64; 3];
        let mut csum = [0u64; 3];
        while end < order.len() && order[end].1 == k {
            let i = order[end].0;
            for a in 0..3 {
                sum[a] += f64::from(xyz[i][a]);
            }
            if let Some(c) = rgb {
                for a in 0..3 {
                    csum[a] += u64::from(c[i][a]);
                }
            }
            end += 1;
        }
        let n = (end - start) as f64;
        out.push(sum.map(|s| (s / n) as f32));
        if let Some(c) = &mut colours {
            let m = (end - start) as u64;
            c.push(csum.map(|s| ((s + m / 2) / m) as u8));
        }
        start = end;
    }
    (out, colours)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn averages_per_voxel() {
        let xyz = [[0.01, 0.01, 0.0], [0.03, 0.05, 0.0], [0.51, 0.0, 0.0]];
        let rgb = [[10, 0, 0], [20, 0, 255], [7, 7, 7]];
        let (p, c) = voxel_downsample(&xyz, Some(&rgb), 0.1);
        assert_eq!(p.len(), 2);
        assert!((p[0][0] - 0.02).abs() < 1e-6 && (p[0][1] - 0.03).abs() < 1e-6);
        assert_eq!(c.unwrap(), vec![[15, 0, 128], [7, 7, 7]]);
    }
}
