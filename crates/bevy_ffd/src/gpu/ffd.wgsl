// Free-form deformation (Sederberg & Parry 1986) in WGSL: the same map as ffd_core
// (eq. 1-3, clamped uniform B-spline or Bernstein bases per axis, NURBS weights, the three
// outside policies), with the exact Jacobian for normals and tangents.
//
// Every GPU mesh's lattices come in three storage buffers shared by all (the arena,
// bevy_ffd::gpu's `GpuArena`): the mesh's `FfdStack` row in `ffd_stacks` (found by its
// `MeshTag`) names its layers' rows in `ffd_layers` (each an `FfdLattice` with a strength
// and a mask; one layer for a mesh with one lattice), and `ffd_control` holds one vec4 per
// control point (each lattice's from its `spans.w` on, flat index (i·(m+1) + j)·(n+1) + k):
// - non-rational: (P − P_rest, 0), and X_ffd = X + Σ B·(P − P_rest), as on the CPU, so a
//   lattice at rest moves nothing;
// - rational: (w·P, w) with the weights divided by the largest, and X_ffd = Σ w·B·P / Σ w·B.
// Strength is applied to the control points before upload. The including shader declares
// `var<storage, read> ffd_stacks: array<FfdStack>`, `ffd_layers: array<FfdLayer>` and
// `ffd_control: array<vec4<f32>>` (WGSL functions cannot take a runtime-sized array) and `const FFD_MAX_TERMS: u32`, the most basis functions non-zero
// on one axis (degree + 1; 65 covers every lattice): the per-axis arrays are that long,
// so a cubic lattice's shader keeps 4 entries an axis, not 65. `bevy_ffd::gpu::GpuLattice` packs both from an `ffd_core::Lattice`,
// and `tests/wgsl.rs` checks this file against ffd_core point by point.

// Added to every control point's index: 0 for this frame's lattices, the stack's
// header.z while `ffd_deform_stack_previous` evaluates the previous frame's.
var<private> ffd_previous: u32 = 0u;

struct FfdLattice {
    // X0 of eq. (1).
    origin: vec4<f32>,
    // The frame's axes S, T, U (columns) and their inverse (rows ∇s, ∇t, ∇u).
    axes: mat3x3<f32>,
    inverse_axes: mat3x3<f32>,
    // l, m, n (entries − 1 of the uploaded net along each axis: on a Blender axis its end
    // points repeat, as Blender's clamped indices read them), and 1 for a rational lattice.
    divisions: vec4<u32>,
    // The degree per axis (Bernstein: the divisions), and the outside policy: 0
    // FollowBoundary, 1 Unaffected, 2 Falloff.
    degrees: vec4<u32>,
    // Knot spans per axis (Bernstein: 1), and where this lattice's control points start
    // in `ffd_control` (a stack's lattices share the buffer).
    spans: vec4<u32>,
    // x: local coordinates this far outside [0, 1] still count as inside. y: the share of
    // the deformation shown, X + y·(F(X) − X) (1, except for strength on a weighted
    // lattice). z: Falloff's distance. w: Blender's interpolation per axis in base 5
    // (s + 5t + 25u; 0 none, 1 Linear, 2 Cardinal, 3 Catmull-Rom, 4 B-Spline).
    tolerance: vec4<f32>,
    // The frame's axes in the space Falloff measures distances in (the lattice entity's).
    distance_axes: mat3x3<f32>,
}

// w(d) = 1 − smoothstep(min(d / distance, 1)) and dw/dd, as ffd_core::falloff (a step
// where the distance is not positive).
fn ffd_falloff(d: f32, distance: f32) -> vec2<f32> {
    if !(distance > 0.0) {
        return select(vec2(1.0, 0.0), vec2(0.0), d > 0.0);
    }
    let x = d / distance;
    if !(x < 1.0) {
        return vec2(0.0);
    }
    return vec2(1.0 - x * x * (3.0 - 2.0 * x), -6.0 * x * (1.0 - x) / distance);
}

// The basis functions of one axis that are non-zero at s: entry r belongs to control
// index first + r.
struct FfdAxis {
    first: u32,
    count: u32,
    value: array<f32, FFD_MAX_TERMS>,
    derivative: array<f32, FFD_MAX_TERMS>,
}

// Blender's interpolation `kind` (1 Linear, 2 Cardinal, 3 Catmull-Rom, 4 B-Spline) on a
// row of `spans` unit cells, as ffd_core's AxisBasis::Blender: the cell's weights as
// polynomials in t, the cell's first net entry = the cell (the net repeats end points).
fn ffd_blender_axis(kind: u32, spans: u32, s: f32) -> FfdAxis {
    var a: FfdAxis;
    let x = s * f32(spans);
    let cell = min(u32(x), spans - 1u);
    let t = x - f32(cell);
    let sp = f32(spans);
    a.first = cell;
    if kind == 1u {
        a.count = 2u;
        a.value[0] = 1.0 - t;
        a.value[1] = t;
        a.derivative[0] = -sp;
        a.derivative[1] = sp;
        return a;
    }
    a.count = 4u;
    let t2 = t * t;
    let t3 = t2 * t;
    if kind == 4u {
        // Uniform cubic B-spline.
        a.value[0] = (1.0 - t) * (1.0 - t) * (1.0 - t) / 6.0;
        a.value[1] = (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0;
        a.value[2] = (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0;
        a.value[3] = t3 / 6.0;
        a.derivative[0] = -0.5 * (1.0 - t) * (1.0 - t) * sp;
        a.derivative[1] = (1.5 * t2 - 2.0 * t) * sp;
        a.derivative[2] = (-1.5 * t2 + t + 0.5) * sp;
        a.derivative[3] = 0.5 * t2 * sp;
        return a;
    }
    // Cardinal spline of tension c (Cardinal 0.71, Catmull-Rom 0.5).
    let c = select(0.5, 0.71, kind == 2u);
    a.value[0] = c * (-t + 2.0 * t2 - t3);
    a.value[1] = 1.0 + (c - 3.0) * t2 + (2.0 - c) * t3;
    a.value[2] = c * t + (3.0 - 2.0 * c) * t2 + (c - 2.0) * t3;
    a.value[3] = c * (t3 - t2);
    a.derivative[0] = c * (-1.0 + 4.0 * t - 3.0 * t2) * sp;
    a.derivative[1] = (2.0 * (c - 3.0) * t + 3.0 * (2.0 - c) * t2) * sp;
    a.derivative[2] = (c + 2.0 * (3.0 - 2.0 * c) * t + 3.0 * (c - 2.0) * t2) * sp;
    a.derivative[3] = c * (3.0 * t2 - 2.0 * t) * sp;
    return a;
}

// The basis of one axis: Blender's where `kind` says so, else Cox–de Boor.
fn ffd_any_axis(kind: u32, p: u32, spans: u32, s: f32) -> FfdAxis {
    if kind != 0u {
        return ffd_blender_axis(kind, spans, s);
    }
    return ffd_axis(p, spans, s);
}

// Knot i of the clamped uniform knot vector: p + 1 zeros, even interior knots, p + 1 ones.
fn ffd_knot(p: u32, spans: u32, i: u32) -> f32 {
    return clamp((f32(i) - f32(p)) / f32(spans), 0.0, 1.0);
}

// Cox–de Boor (Bernstein is the B-spline with one span), and the derivatives from the
// degree p − 1 row: N'_i,p = p/(t_(i+p) − t_i)·N_i,(p−1) − p/(t_(i+p+1) − t_(i+1))·N_(i+1),(p−1).
fn ffd_axis(p: u32, spans: u32, s: f32) -> FfdAxis {
    var a: FfdAxis;
    let cell = min(u32(s * f32(spans)), spans - 1u);
    let span = cell + p;
    a.first = cell;
    a.count = p + 1u;
    var left: array<f32, FFD_MAX_TERMS>;
    var right: array<f32, FFD_MAX_TERMS>;
    a.value[0] = 1.0;
    for (var j = 1u; j <= p; j++) {
        if j == p {
            let pf = f32(p);
            for (var r = 0u; r <= p; r++) {
                var d = 0.0;
                if r > 0u {
                    let den = ffd_knot(p, spans, span + r) - ffd_knot(p, spans, span + r - p);
                    if den > 0.0 {
                        d += pf * a.value[r - 1u] / den;
                    }
                }
                if r < p {
                    let den = ffd_knot(p, spans, span + r + 1u) - ffd_knot(p, spans, span + r + 1u - p);
                    if den > 0.0 {
                        d -= pf * a.value[r] / den;
                    }
                }
                a.derivative[r] = d;
            }
        }
        left[j] = s - ffd_knot(p, spans, span + 1u - j);
        right[j] = ffd_knot(p, spans, span + j) - s;
        var saved = 0.0;
        for (var r = 0u; r < j; r++) {
            let tmp = a.value[r] / (right[r + 1u] + left[j - r]);
            a.value[r] = saved + right[r + 1u] * tmp;
            saved = left[j - r] * tmp;
        }
        a.value[j] = saved;
    }
    return a;
}

struct FfdPoint {
    position: vec3<f32>,
    // J = ∂X_ffd/∂X.
    jacobian: mat3x3<f32>,
}

// Eq. (3) at rest position x, with the Jacobian.
fn ffd_deform(lattice: FfdLattice, x: vec3<f32>) -> FfdPoint {
    // Eq. (1): (s, t, u) = [S T U]⁻¹ (X − X0).
    let stu = lattice.inverse_axes * (x - lattice.origin.xyz);
    let c = clamp(stu, vec3(0.0), vec3(1.0));
    let offset = stu - c;
    let tol = lattice.tolerance.x;
    let outside = any(abs(offset) > vec3(tol));
    var out: FfdPoint;
    if outside && lattice.degrees.w == 1u {
        // OutsidePolicy::Unaffected.
        out.position = x;
        out.jacobian = mat3x3<f32>(vec3(1.0, 0.0, 0.0), vec3(0.0, 1.0, 0.0), vec3(0.0, 0.0, 1.0));
        return out;
    }
    let kinds = u32(lattice.tolerance.w);
    let bs = ffd_any_axis(kinds % 5u, lattice.degrees.x, lattice.spans.x, c.x);
    let bt = ffd_any_axis((kinds / 5u) % 5u, lattice.degrees.y, lattice.spans.y, c.y);
    let bu = ffd_any_axis(kinds / 25u, lattice.degrees.z, lattice.spans.z, c.z);
    let base = lattice.spans.w + ffd_previous;
    let stride_j = lattice.divisions.z + 1u;
    let stride_i = (lattice.divisions.y + 1u) * stride_j;
    // Σ B·Q and its partial derivatives along s, t, u.
    var sum = vec4(0.0);
    var ds = vec4(0.0);
    var dt = vec4(0.0);
    var du = vec4(0.0);
    for (var i = 0u; i < bs.count; i++) {
        for (var j = 0u; j < bt.count; j++) {
            let row = base + (bs.first + i) * stride_i + (bt.first + j) * stride_j + bu.first;
            for (var k = 0u; k < bu.count; k++) {
                let q = ffd_control[row + k];
                let b = bs.value[i] * bt.value[j];
                sum += b * bu.value[k] * q;
                ds += bs.derivative[i] * bt.value[j] * bu.value[k] * q;
                dt += bs.value[i] * bt.derivative[j] * bu.value[k] * q;
                du += b * bu.derivative[k] * q;
            }
        }
    }
    // M_a = ∂(X_ffd − X)/∂a, a = s, t, u.
    var m = array<vec3<f32>, 3>(ds.xyz, dt.xyz, du.xyz);
    if lattice.divisions.w == 1u {
        // Rational: X = A/W, ∂X = (∂A − X ∂W)/W, less the rest map's axis.
        let f = sum.xyz / sum.w;
        out.position = f + lattice.axes * offset;
        var parts = array<vec4<f32>, 3>(ds, dt, du);
        for (var a = 0u; a < 3u; a++) {
            m[a] = (parts[a].xyz - f * parts[a].w) / sum.w - lattice.axes[a];
        }
    } else {
        // X_ffd = X + Σ B·(P − P_rest); outside, the boundary point's displacement.
        out.position = x + sum.xyz;
    }
    // A clamped axis does not vary with X (within the tolerance the point is on the box).
    for (var a = 0u; a < 3u; a++) {
        if abs(offset[a]) > tol {
            m[a] = vec3(0.0);
        }
    }
    // J = I + Σ_a M_a ⊗ ∇a, with ∇a the rows of [S T U]⁻¹.
    let g = transpose(lattice.inverse_axes);
    var jac = mat3x3<f32>(vec3(1.0, 0.0, 0.0), vec3(0.0, 1.0, 0.0), vec3(0.0, 0.0, 1.0));
    for (var col = 0u; col < 3u; col++) {
        jac[col] += m[0] * g[0][col] + m[1] * g[1][col] + m[2] * g[2][col];
    }
    // Falloff outside: X' = X + w·(X_f − X), J' = I + w·(J_f − I) + (X_f − X) ⊗ ∇w, with
    // d = |A_d·offset| and ∇d = Σ_a (A_d,a · v / d) ∇a over the axes the point is out on.
    let identity3 = mat3x3<f32>(vec3(1.0, 0.0, 0.0), vec3(0.0, 1.0, 0.0), vec3(0.0, 0.0, 1.0));
    if lattice.degrees.w == 2u && any(offset != vec3(0.0)) {
        let v = lattice.distance_axes * offset;
        let d = length(v);
        let w = ffd_falloff(d, lattice.tolerance.z);
        let moved = out.position - x;
        var grad_d = vec3(0.0);
        if d > 0.0 {
            for (var a = 0u; a < 3u; a++) {
                if offset[a] != 0.0 {
                    grad_d += g[a] * (dot(lattice.distance_axes[a], v) / d);
                }
            }
        }
        let grad_w = grad_d * w.y;
        out.position = x + w.x * moved;
        jac = identity3 + w.x * (jac - identity3);
        for (var col = 0u; col < 3u; col++) {
            jac[col] += moved * grad_w[col];
        }
    }
    // A share b of the deformation: X + b·(F(X) − X), with J' = (1 − b)·I + b·J.
    let b = lattice.tolerance.y;
    if b != 1.0 {
        out.position = x + b * (out.position - x);
        let identity = mat3x3<f32>(vec3(1.0, 0.0, 0.0), vec3(0.0, 1.0, 0.0), vec3(0.0, 0.0, 1.0));
        jac = (1.0 - b) * identity + b * jac;
    }
    out.jacobian = jac;
    return out;
}

// n' ∝ cof(J)·n, the columns of cof(J) being c1×c2, c2×c0, c0×c1: normals stay normal to
// the deformed surface.
fn ffd_normal(jacobian: mat3x3<f32>, n: vec3<f32>) -> vec3<f32> {
    let c0 = jacobian[0];
    let c1 = jacobian[1];
    let c2 = jacobian[2];
    let v = cross(c1, c2) * n.x + cross(c2, c0) * n.y + cross(c0, c1) * n.z;
    let len = length(v);
    if len > 1e-20 {
        return v / len;
    }
    return n;
}

// t' ∝ J·t, the handedness w kept; the rest tangent where J·t vanishes.
fn ffd_tangent(jacobian: mat3x3<f32>, t: vec4<f32>) -> vec4<f32> {
    let v = jacobian * t.xyz;
    let len = length(v);
    if len > 1e-20 {
        return vec4<f32>(v / len, t.w);
    }
    return t;
}

// A mask's weight m at rest position x (mesh space) and ∇m: 1 inside a sphere or box in
// the mask's space, fading to 0 over its falloff (as bevy_ffd::FfdMaskSource).
struct FfdMask {
    // x: 0 none, 1 sphere, 2 box, 3 painted (m is the layer's channel of the vertex's
    // painted weights, as the CPU evaluated them: inverted and averaged at seams; ∇m = 0);
    // y: 1 if inverted.
    kind: vec4<u32>,
    // Mesh space → mask space: q = axes·x + origin.
    axes: mat3x3<f32>,
    origin: vec4<f32>,
    // Sphere: centre and radius; box: half extents.
    shape: vec4<f32>,
    // x: the falloff's width.
    falloff: vec4<f32>,
}

// One layer of a stack: its lattice (in mesh space, blend applied), its strength and mask.
struct FfdLayer {
    lattice: FfdLattice,
    mask: FfdMask,
    // x: the layer's strength.
    strength: vec4<f32>,
}

// A mesh's row in the arena: header.x layers, header.y = 1 for FfdCompose::Additive;
// header.z: how far after this frame's control points the previous frame's start in
// `ffd_control` (each lattice's at its own start + header.z; 0: the same as this
// frame's), for motion vectors; `layers`: the rows of its layers in `ffd_layers`, layer
// k's in entry k / 4, component k % 4.
struct FfdStack {
    header: vec4<u32>,
    layers: array<vec4<u32>, 2>,
}

// (m, ∇m) of `mask` at x, for a vertex whose painted weight for this layer is `painted`.
fn ffd_mask(mask: FfdMask, x: vec3<f32>, painted: f32) -> vec4<f32> {
    if mask.kind.x == 0u {
        return vec4(1.0, 0.0, 0.0, 0.0);
    }
    if mask.kind.x == 3u {
        return vec4(painted, 0.0, 0.0, 0.0);
    }
    let q = mask.axes * x + mask.origin.xyz;
    var w = vec2(1.0, 0.0);
    var dir = vec3(0.0);
    if mask.kind.x == 1u {
        let r = q - mask.shape.xyz;
        let len = length(r);
        w = ffd_falloff(max(len - mask.shape.w, 0.0), mask.falloff.x);
        if len > mask.shape.w {
            dir = r / len;
        }
    } else {
        let o = sign(q) * max(abs(q) - mask.shape.xyz, vec3(0.0));
        let d = length(o);
        w = ffd_falloff(d, mask.falloff.x);
        if d > 0.0 {
            dir = o / d;
        }
    }
    // ∇_x m = Aᵀ ∇_q m.
    var out = vec4(w.x, transpose(mask.axes) * (dir * w.y));
    if mask.kind.y == 1u {
        out = vec4(1.0 - out.x, -out.yzw);
    }
    return out;
}

// The whole stack at rest position x, with the Jacobian of the chain: sequential,
// Y_k = Y + w·(F_k(Y) − Y) with w = s·m(x) and dY_k/dx = (I + w·(J_k − I))·dY/dx +
// (F_k(Y) − Y) ⊗ s∇m; additive, x + Σ w·(F_k(x) − x) with J = I + Σ (w·(J_k − I) + (F_k − x) ⊗ s∇m).
// As bevy_ffd's CPU path (stack.rs). `stack`: the mesh's row in `ffd_stacks` (its
// `MeshTag`). `painted`: the vertex's painted weights, layer k's
// in channel k % 4 of entry k / 4 (read only by layers with a painted mask; the arena's
// `ffd_painted` slab, or 1 for a mesh without painted masks: mesh_vertex.wgsl's
// `ffd_painted_of`).
fn ffd_deform_stack(stack: u32, x: vec3<f32>, painted: array<vec4<f32>, 2>) -> FfdPoint {
    // (A local copy: a value array is indexed by constants only.)
    var weights = painted;
    let identity = mat3x3<f32>(vec3(1.0, 0.0, 0.0), vec3(0.0, 1.0, 0.0), vec3(0.0, 0.0, 1.0));
    let header = ffd_stacks[stack].header;
    let additive = header.y == 1u;
    var y = x;
    var jac = identity;
    var sum = vec3(0.0);
    var jsum = mat3x3<f32>(vec3(0.0), vec3(0.0), vec3(0.0));
    for (var k = 0u; k < header.x; k++) {
        let layer = ffd_layers[ffd_stacks[stack].layers[k / 4u][k % 4u]];
        var input = y;
        if additive {
            input = x;
        }
        let s = layer.strength.x;
        let m = ffd_mask(layer.mask, x, weights[min(k / 4u, 1u)][k % 4u]);
        let w = s * m.x;
        let g = m.yzw * s;
        if w == 0.0 && all(g == vec3(0.0)) {
            // Masked out here: the layer changes nothing, and costs only its mask.
            continue;
        }
        let p = ffd_deform(layer.lattice, input);
        let d = p.position - input;
        let outer = mat3x3<f32>(d * g.x, d * g.y, d * g.z);
        let local = (p.jacobian - identity) * w;
        if additive {
            sum += d * w;
            jsum += local + outer;
        } else {
            y = input + d * w;
            jac = (identity + local) * jac + outer;
        }
    }
    var out: FfdPoint;
    if additive {
        out.position = x + sum;
        out.jacobian = identity + jsum;
    } else {
        out.position = y;
        out.jacobian = jac;
    }
    return out;
}

// `ffd_deform_stack` with the previous frame's control points (the position a vertex had
// in the last frame, for motion vectors): the lattice's own motion, besides the mesh's.
fn ffd_deform_stack_previous(stack: u32, x: vec3<f32>, painted: array<vec4<f32>, 2>) -> FfdPoint {
    ffd_previous = ffd_stacks[stack].header.z;
    let p = ffd_deform_stack(stack, x, painted);
    ffd_previous = 0u;
    return p;
}
