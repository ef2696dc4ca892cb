// The lecture notes' model in GLSL: the same formulas as photofit/model.py (checked against it by
// tests/test_synth.py). All vectors are unit vectors in camera (view) space.
//   C = w (I_a k_a + I_i k_d max(L.N, 0)) + t I_i k_sp max(R.V, 0)^n,  R = 2N(L.N) - L,
// and the specular term is zero where L.N <= 0. With blinn = 1 the highlight is Blinn-Phong's
// max(N.H, 0)^n, H = (L + V)/|L + V| (photofit.model.blinn_scalar). The registry's other lobes
// are not written here: photofit renders them with its scanline shader.
uniform vec3 light_direction;   // L, toward the light
uniform vec3 light_colour;      // I_i (I_s)
uniform vec3 ambient_colour;    // I_a
uniform vec3 surface_colour;    // w (C_s)
uniform vec3 specular_tint;     // t: white (Phong formula) or w (Gouraud formula)
uniform float kd;
uniform float ka;
uniform float ks;
uniform float shininess;        // n
uniform int blinn;              // 1: Blinn-Phong's half-vector lobe; 0: the notes' Phong lobe
uniform int perspective;        // 1: V = -p/|p|; 0: V = (0, 0, 1)

vec3 view_vector(vec3 view_position)
{
    return perspective == 1 ? normalize(-view_position) : vec3(0.0, 0.0, 1.0);
}

vec3 notes_model(vec3 N, vec3 V)
{
    float l_dot_n = dot(light_direction, N);
    float diffuse = max(l_dot_n, 0.0);
    vec3 R = 2.0 * N * l_dot_n - light_direction;
    float cosine = blinn == 1 ? dot(N, normalize(light_direction + V)) : dot(R, V);
    float highlight = l_dot_n <= 0.0 ? 0.0 : pow(max(cosine, 0.0), shininess);
    return surface_colour * (ambient_colour * ka + light_colour * kd * diffuse)
         + specular_tint * light_colour * ks * highlight;
}
