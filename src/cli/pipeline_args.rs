//! The dataset-shaping flags every command that writes a dataset shares (`ingest SOURCE`, `retarget
//! --dataset`), with their defaults taken from the library's [`IngestOptions::default`].

use clap::{Args, ValueEnum};
use satdata::chunk::ChunkOptions;
use satdata::joint_limits::LimitPolicy;
use satdata::pipeline::IngestOptions;
use satdata::pointcloud::{CloudOptions, CropBox};
use satdata::resample::ResampleOptions;
use satdata::shard::ShardWriterOptions;

fn defaults() -> IngestOptions {
    IngestOptions::default()
}

/// Resampling, chunking, point-cloud and shard flags.
#[derive(Debug, Args)]
pub struct PipelineArgs {
    /// Dataset frame rate: episodes are resampled to it (Hz).
    #[arg(long, default_value_t = defaults().resample.fps)]
    pub fps: f64,
    /// Action horizon T: steps per joint trajectory.
    #[arg(long, short = 'T', default_value_t = defaults().chunk.horizon)]
    pub horizon: usize,
    /// Observation history T_o: point-cloud frames per sample.
    #[arg(long, default_value_t = defaults().chunk.obs_horizon)]
    pub obs_horizon: usize,
    /// Frames between sample anchors.
    #[arg(long, default_value_t = defaults().chunk.stride)]
    pub stride: usize,
    /// Most padded (masked) steps per sample [default: T-1].
    #[arg(long)]
    pub max_pad: Option<usize>,
    /// Points per stored cloud N (farthest point sampling, FPS order).
    #[arg(long, short = 'N', default_value_t = defaults().clouds.points)]
    pub points: usize,
    /// Crop box for clouds: xmin,ymin,zmin,xmax,ymax,zmax (metres).
    // (No `num_args = 6`: with it clap wanted six separate arguments and refused `x0,y0,z0,x1,y1,z1`;
    // `options` checks the count.)
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub crop: Option<Vec<f32>>,
    /// Voxel size for downsampling clouds before FPS (metres).
    #[arg(long)]
    pub voxel: Option<f32>,
    /// Longest gap between joint samples that is interpolated (s); longer gaps split the episode.
    #[arg(long, default_value_t = defaults().resample.max_gap)]
    pub max_gap: f64,
    /// Oldest a point cloud may be to serve a frame (s).
    #[arg(long, default_value_t = defaults().resample.cloud_staleness)]
    pub cloud_staleness: f64,
    /// Rows per Parquet row group.
    #[arg(long, default_value_t = defaults().writer.row_group_rows)]
    pub row_group_rows: usize,
    /// Start a new shard after this many MiB (fractions allowed).
    #[arg(long, default_value_t = (defaults().writer.max_shard_bytes >> 20) as f64)]
    pub shard_mib: f64,
    /// zstd compression level.
    #[arg(long, default_value_t = defaults().writer.zstd_level)]
    pub zstd_level: i32,
    /// Joint values beyond the codebook limits: `clamp` them onto the limits, or `keep` them as recorded.
    /// Either way they are counted per joint in the summary and the manifest.
    #[arg(long, value_enum, default_value_t = LimitsArg::from(defaults().limits))]
    pub limits: LimitsArg,
}

/// `--limits`: what happens to joint values beyond the codebook limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LimitsArg {
    /// Move them onto the nearest limit.
    Clamp,
    /// Write them as recorded.
    Keep,
}

impl From<LimitPolicy> for LimitsArg {
    fn from(p: LimitPolicy) -> LimitsArg {
        match p {
            LimitPolicy::Clamp => LimitsArg::Clamp,
            LimitPolicy::Keep => LimitsArg::Keep,
        }
    }
}

impl From<LimitsArg> for LimitPolicy {
    fn from(a: LimitsArg) -> LimitPolicy {
        match a {
            LimitsArg::Clamp => LimitPolicy::Clamp,
            LimitsArg::Keep => LimitPolicy::Keep,
        }
    }
}

impl PipelineArgs {
    /// The library options these flags give (`overwrite`: replace an existing dataset).
    pub fn options(&self, overwrite: bool) -> anyhow::Result<IngestOptions> {
        let crop = match &self.crop {
            None => None,
            Some(v) if v.len() == 6 => Some(CropBox {
                min: [v[0], v[1], v[2]],
                max: [v[3], v[4], v[5]],
            }),
            Some(v) => anyhow::bail!("--crop takes 6 numbers, got {}", v.len()),
        };
        Ok(IngestOptions {
            resample: ResampleOptions {
                fps: self.fps,
                max_gap: self.max_gap,
                cloud_staleness: self.cloud_staleness,
            },
            chunk: ChunkOptions {
                horizon: self.horizon,
                obs_horizon: self.obs_horizon,
                stride: self.stride,
                max_pad: self.max_pad.unwrap_or(self.horizon.saturating_sub(1)),
            },
            clouds: CloudOptions {
                points: self.points,
                crop,
                voxel: self.voxel,
            },
            writer: ShardWriterOptions {
                row_group_rows: self.row_group_rows,
                max_shard_bytes: ((self.shard_mib * 1048576.0) as u64).max(1),
                zstd_level: self.zstd_level,
            },
            overwrite,
            resume: false,
            limits: self.limits.into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Debug, Parser)]
    struct Flags {
        #[command(flatten)]
        pipeline: PipelineArgs,
    }

    #[test]
    fn defaults_are_the_library_defaults() {
        let f = Flags::try_parse_from(["satdata"]).unwrap();
        assert_eq!(f.pipeline.options(false).unwrap(), IngestOptions::default());
        let f = Flags::try_parse_from(["satdata", "--crop", "0,0,-1,1,1,1", "--max-gap", "0.5"])
            .unwrap();
        let o = f.pipeline.options(true).unwrap();
        assert_eq!(
            o.clouds.crop.map(|c| (c.min, c.max)),
            Some(([0.0, 0.0, -1.0], [1.0; 3]))
        );
        assert_eq!((o.resample.max_gap, o.overwrite), (0.5, true));
        let f = Flags::try_parse_from(["satdata", "--crop", "0,0,0"]).unwrap();
        let e = f.pipeline.options(false).unwrap_err().to_string();
        assert_eq!(e, "--crop takes 6 numbers, got 3");
    }
}
