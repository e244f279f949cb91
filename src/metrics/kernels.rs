//! Vector kernels of the sparse solver: eight-lane dot products and fused passes.

/// The sum of eight lane sums, pairwise (the order every eight-lane sum here uses).
#[inline(always)]
fn lane_sum(a: &[f64; 8]) -> f64 {
    ((a[0] + a[4]) + (a[1] + a[5])) + ((a[2] + a[6]) + (a[3] + a[7]))
}

/// A fused pass over vectors of length `n` with K sums: `body(j, len, acc)` handles entries
/// j..j + len (adding entry j + k's terms to acc[s][k]), eight at a time and then the rest;
/// returns the K sums. Eight lanes, as in [`dot`]: the additions overlap and, the length of
/// a whole chunk being known, the loops vectorise.
#[inline(always)]
pub(super) fn fused<const K: usize>(
    n: usize,
    mut body: impl FnMut(usize, usize, &mut [[f64; 8]; K]),
) -> [f64; K] {
    let mut acc = [[0.0f64; 8]; K];
    let whole = n - n % 8;
    let mut j = 0;
    while j < whole {
        body(j, 8, &mut acc);
        j += 8;
    }
    body(whole, n - whole, &mut acc);
    acc.map(|a| lane_sum(&a))
}

/// Several dot products in one pass over the vectors, each exactly [`dot`]'s.
pub(super) fn dots<const K: usize>(pairs: [(&[f64], &[f64]); K]) -> [f64; K] {
    let n = pairs.first().map_or(0, |p| p.0.len());
    let mut acc = [[0.0f64; 8]; K];
    let whole = n - n % 8;
    let mut start = 0;
    while start < whole {
        for (acc, (a, b)) in acc.iter_mut().zip(&pairs) {
            let (x, y) = (&a[start..start + 8], &b[start..start + 8]);
            for k in 0..8 {
                acc[k] += x[k] * y[k];
            }
        }
        start += 8;
    }
    std::array::from_fn(|j| {
        let (a, b) = pairs[j];
        let acc = &acc[j];
        let tail: f64 = a[whole..].iter().zip(&b[whole..]).map(|(x, y)| x * y).sum();
        lane_sum(acc) + tail
    })
}

pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    // Eight partial sums: the additions overlap and vectorise (one running sum is bound by
    // the latency of each addition).
    let mut acc = [0.0f64; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    lane_sum(&acc) + tail
}

/// Removes the mean (the component along the constant vector).
pub(super) fn deflate(x: &mut [f64]) {
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    x.iter_mut().for_each(|v| *v -= mean);
}
