#version 330 core
// Fragment stage of pyrender-phong: writes linear, unclamped colour to a float framebuffer.
in vec3 view_position;
in vec3 view_normal;
in vec3 vertex_colour;

out vec4 frag_color;

//INCLUDE notes_model.glsl

void main()
{
#if defined(SHADING_GOURAUD)
    vec3 colour = vertex_colour;                                  // interpolated colours
#elif defined(SHADING_FLAT)
    // the face's own normal, from the screen-space derivatives of the position
    vec3 face_normal = normalize(cross(dFdx(view_position), dFdy(view_position)));
    vec3 colour = notes_model(face_normal, view_vector(view_position));
#else
    vec3 colour = notes_model(normalize(view_normal), view_vector(view_position));  // per pixel
#endif
    frag_color = vec4(colour, 1.0);
}
