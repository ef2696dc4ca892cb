#version 330 core
// Vertex stage of pyrender-phong. SHADING_FLAT, SHADING_GOURAUD or SHADING_PHONG is defined.
layout(location = 0) in vec3 position;
layout(location = NORMAL_LOC) in vec3 normal;
layout(location = INST_M_LOC) in mat4 inst_m;

uniform mat4 M;
uniform mat4 V;
uniform mat4 P;

out vec3 view_position;
out vec3 view_normal;
out vec3 vertex_colour;

//INCLUDE notes_model.glsl

void main()
{
    mat4 model_view = V * M * inst_m;
    vec4 p = model_view * vec4(position, 1.0);
    view_position = p.xyz;
    view_normal = normalize(mat3(model_view) * normal);  // rigid poses: no inverse-transpose
#ifdef SHADING_GOURAUD
    vertex_colour = notes_model(view_normal, view_vector(view_position));  // per vertex
#else
    vertex_colour = vec3(0.0);
#endif
    gl_Position = P * p;
}
